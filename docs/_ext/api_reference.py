"""The API reference's house rules, as a Sphinx extension.

* **Public paths resolve.** Pages and docstrings name objects where users import them
  (``posture_gym.control.ILQRPolicy``, ``optimizers.MQEA``); the reference documents each
  where it is defined (``posture_gym.control.policy.ILQRPolicy``). A reference that does
  not resolve is imported and sent to its defining module's entry.
* **Attribute docstrings are sentences.** Napoleon reads an attribute's first line
  ``"Phrase: more"`` as ``type: description``; here types come from the annotations, so
  that first line is kept as written.
* **Tutorials re-run when the library changes.** The tutorials' execution cache is keyed
  on each notebook's code; a hash of the package sources joins that key (as the kernel's
  display name), so a warm build re-executes every tutorial after a change to
  ``posture_gym`` or ``optimizers`` and reuses the cache otherwise.
"""

from __future__ import annotations

import hashlib
import importlib
import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("posture_gym", "optimizers")
KERNELSPEC = re.compile(r"^kernelspec:\n  name: python3\n", re.MULTILINE)


def source_hash() -> str:
    """A hash of every Python source of the two packages."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            digest.update(str(path.relative_to(ROOT)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _defined_at(target: str) -> str | None:
    """The dotted path where the object ``target`` names is defined, if it imports."""
    parts = target.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for name in parts[cut:]:
                obj = getattr(obj, name)
        except AttributeError:
            return None
        module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        if module and qualname and f"{module}.{qualname}" != target:
            return f"{module}.{qualname}"
        return None
    return None


def resolve_public_path(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    """A reference by a public path, or by a name the referring module imports, or by a
    suffix that one documented object ends with, to that object's entry."""
    if node.get("refdomain") != "py":
        return None
    target, module = str(node.get("reftarget", "")), node.get("py:module")
    domain = env.get_domain("py")
    names = [target] if target.startswith(PACKAGES) else []
    if module:
        names += [f"{module}.{node['py:class']}.{target}"] if node.get("py:class") else []
        names.append(f"{module}.{target}")
    for name in names:
        defined = _defined_at(name)
        if defined is not None and defined in domain.objects:
            return domain.resolve_xref(env, node["refdoc"], app.builder, "obj", defined, node, contnode)
    suffix = [name for name in domain.objects if name.endswith(f".{target}")]
    if len(suffix) == 1:
        return domain.resolve_xref(env, node["refdoc"], app.builder, "obj", suffix[0], node, contnode)
    return None


ATTRIBUTES = ("attribute", "data", "property")
_written: dict[str, list[str]] = {}


def remember_attribute_docstring(
    app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """Before napoleon: keep an attribute's docstring as written."""
    if what in ATTRIBUTES:
        _written[name] = list(lines)


def restore_attribute_docstring(
    app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """After napoleon: the attribute's docstring as written (no ``type:`` split off it)."""
    if what in ATTRIBUTES and name in _written:
        lines[:] = _written.pop(name)


def key_tutorials_on_the_sources(app: Any, docname: str, source: list[str]) -> None:
    """The notebook's kernelspec names the package sources' hash (jupyter-cache keys on it)."""
    if KERNELSPEC.search(source[0]):
        name = f"posture-gym sources {app.config.api_source_hash}"
        tag = f"kernelspec:\n  name: python3\n  display_name: {name}\n"
        source[0] = KERNELSPEC.sub(tag, source[0], count=1)


def setup(app: Any) -> dict[str, Any]:
    app.add_config_value("api_source_hash", source_hash(), "env")  # a change re-reads every page
    app.connect("missing-reference", resolve_public_path)
    app.connect("autodoc-process-docstring", remember_attribute_docstring, priority=400)  # napoleon: 500
    app.connect("autodoc-process-docstring", restore_attribute_docstring, priority=600)
    app.connect("source-read", key_tutorials_on_the_sources)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
