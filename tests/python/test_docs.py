"""The documentation is tested.

* Every ```python block of docs/*.md and README.md runs (blocks of one file share a namespace,
  in file order, like a notebook). A block preceded by ``<!-- no-test -->`` is skipped.
* Every ```cpp block that defines ``main`` is compiled against the installed package
  (as in test_installed_cpp.py) and run; other ```cpp blocks need ``<!-- no-test -->``.
* docs/api.md: every name it documents exists, and every public name of the binding (``mpic``,
  its classes and enum values) and of ``mpic.safety`` is documented there.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
NO_TEST = "<!-- no-test -->"
#: a block that runs for minutes is a doc bug (a reader waits for it), not a speed measurement: the
#: bound is far above the few seconds the longest block takes, so a loaded machine cannot trip it
BLOCK_SECONDS = 300.0


def _blocks(path: Path, lang: str):
    """(line number, code, skipped) of every fenced block of ``lang`` in ``path``."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out, i = [], 0
    while i < len(lines):
        if lines[i].strip() == f"```{lang}":
            start = i
            j = i + 1
            while j < len(lines) and lines[j].strip() != "```":
                j += 1
            k = start - 1
            while k >= 0 and not lines[k].strip():
                k -= 1
            skipped = k >= 0 and lines[k].strip() == NO_TEST
            out.append((start + 1, "\n".join(lines[start + 1:j]), skipped))
            i = j + 1
        else:
            i += 1
    return out


DOC_FILES = sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]


def test_docs_exist():
    names = {p.name for p in DOCS.glob("*.md")}
    assert {"theory.md", "tutorial.md", "api.md", "tuning.md"} <= names, names


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: p.name)
def test_python_blocks_run(path, tmp_path, monkeypatch):
    blocks = _blocks(path, "python")
    if not blocks:
        pytest.skip("no python blocks")
    monkeypatch.chdir(tmp_path)  # snippets that write files write them here ...
    if (ROOT / "examples").is_dir():  # ... and find the example task files as from the repository root
        (tmp_path / "examples").symlink_to(ROOT / "examples", target_is_directory=True)
    ns: dict = {"__name__": f"docs_{path.stem}"}
    for line, code, skipped in blocks:
        if skipped:
            continue
        t0 = time.perf_counter()
        try:
            exec(compile(code, f"{path.name}:{line}", "exec"), ns)
        except Exception as e:  # pragma: no cover - the message is the point
            raise AssertionError(f"{path.name}, block at line {line} failed: {type(e).__name__}: {e}") from e
        dt = time.perf_counter() - t0
        assert dt < BLOCK_SECONDS, f"{path.name}, block at line {line} took {dt:.1f} s"


def test_few_blocks_skipped():
    skipped = [(p.name, line) for p in DOC_FILES for line, _, s in _blocks(p, "python") + _blocks(p, "cpp") if s]
    assert len(skipped) <= 3, skipped


def test_cpp_blocks_are_programs_or_marked():
    for p in DOC_FILES:
        for line, code, skipped in _blocks(p, "cpp"):
            assert skipped or re.search(r"\bint\s+main\s*\(", code), f"{p.name}:{line}: cpp block without main"


@pytest.mark.packaging
@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not found")
def test_cpp_blocks_compile_and_run(tmp_path):
    import mpic

    progs = [(p, line, code) for p in DOC_FILES for line, code, s in _blocks(p, "cpp")
             if not s and re.search(r"\bint\s+main\s*\(", code)]
    assert progs, "the docs should contain at least one complete C++ program"
    src = tmp_path / "src"
    src.mkdir()
    cm = ["cmake_minimum_required(VERSION 3.18)", "project(mpic_docs CXX)", "find_package(mpic REQUIRED CONFIG)"]
    names = []
    for i, (p, line, code) in enumerate(progs):
        name = f"doc_{p.stem}_{line}"
        (src / f"{name}.cpp").write_text(code + "\n")
        cm += [f"add_executable({name} {name}.cpp)", f"target_link_libraries({name} PRIVATE mpic::mpic)"]
        names.append((name, p, line))
    (src / "CMakeLists.txt").write_text("\n".join(cm) + "\n")
    cmeel = subprocess.run([sys.executable, "-m", "cmeel", "cmake"], capture_output=True, text=True, check=True)
    paths = f"{mpic.cmake_prefix()};{cmeel.stdout.strip()}"
    build = tmp_path / "build"
    r = subprocess.run(["cmake", "-S", str(src), "-B", str(build), f"-DCMAKE_PREFIX_PATH={paths}",
                        "-DCMAKE_BUILD_TYPE=Release"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run(["cmake", "--build", str(build), "-j2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    for name, p, line in names:
        run = subprocess.run([str(build / name)], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, f"{p.name}:{line}: exit {run.returncode}\n{run.stdout}{run.stderr}"


# ---------------------------------------------------------------------------- api.md coverage
API = DOCS / "api.md"
_HEAD = re.compile(r"^#{2,4}\s+`([^`]+)`")
_MEMBER_TABLES = ("member", "value", "field")  # tables whose first column lists names to check


def _cells(line: str):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _api_sections():
    """{heading name: [member names]} for the headings `mpic...` / `mpic::...` of api.md. The
    members are the backticked names in the first column of the tables under the heading whose
    first header cell mentions member, value or field (argument tables are not checked here)."""
    sec, cur, collect = {}, None, False
    lines = API.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        h = _HEAD.match(line)
        if h:
            cur = h.group(1).split("(")[0].strip()
            sec.setdefault(cur, [])
            collect = False
            continue
        if not line.startswith("|"):
            collect = False
            continue
        if i + 1 < len(lines) and re.match(r"^\|[\s|:-]+\|$", lines[i + 1].strip()):  # a header row
            first = _cells(line)[0].lower()
            collect = any(w in first for w in _MEMBER_TABLES)
            continue
        if collect and cur is not None and not re.match(r"^\|[\s|:-]+\|$", line.strip()):
            for tick in re.findall(r"`([^`]+)`", _cells(line)[0]):
                name = re.split(r"[(\s=\[]", tick.strip(), maxsplit=1)[0]
                if name:
                    sec[cur].append(name)
    return sec


def _resolve(dotted: str):
    import importlib

    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for a in parts[i:]:
            obj = getattr(obj, a)
        return obj
    raise ImportError(dotted)


def _public(obj):
    return {n for n in dir(obj) if not n.startswith("_")}


_INT_NOISE = _public(int)  # methods an arithmetic enum inherits from int


def _has_member(obj, name: str) -> bool:
    """An attribute, a dataclass field, a constructor parameter or an instance attribute
    (``self.name`` in the class source) of obj."""
    import inspect

    if hasattr(obj, name) or name in getattr(obj, "__dataclass_fields__", {}):
        return True
    try:
        if name in inspect.signature(obj).parameters:
            return True
    except (TypeError, ValueError):
        pass
    try:
        return f"self.{name}" in inspect.getsource(obj)
    except (TypeError, OSError):
        return False


def test_api_documented_names_exist():
    sec = _api_sections()
    assert sec, "api.md has no `mpic...` sections"
    headers = "\n".join(p.read_text(encoding="utf-8") for p in sorted((ROOT / "include" / "mpic").rglob("*.hpp")))
    missing = []
    for head, members in sec.items():
        if "::" in head:  # C++: the name and its members appear in the headers
            for n in [head.split("::")[-1]] + members:
                if not re.search(rf"\b{re.escape(n)}\b", headers):
                    missing.append(f"{head}: {n}")
            continue
        try:
            obj = _resolve(head)
        except (ImportError, AttributeError):
            missing.append(head)
            continue
        for n in members:
            if not _has_member(obj, n):
                missing.append(f"{head}.{n}")
    assert not missing, f"documented in api.md but not in the code: {missing}"


def test_api_documents_every_public_binding_name():
    import mpic
    import mpic.safety

    sec = _api_sections()
    text = API.read_text(encoding="utf-8")
    undocumented = []
    for name in mpic.__all__:
        obj = getattr(mpic, name)
        if not isinstance(obj, type):  # functions: named anywhere in api.md
            if f"`mpic.{name}" not in text:
                undocumented.append(f"mpic.{name}")
            continue
        if f"mpic.{name}" not in sec:
            undocumented.append(f"mpic.{name}")
            continue
        if isinstance(obj, type):
            noise = _INT_NOISE if issubclass(obj, int) else set()
            for attr in _public(obj) - noise:
                if attr not in sec[f"mpic.{name}"]:
                    undocumented.append(f"mpic.{name}.{attr}")
    # the simulation modules grow quickly; their documented names are checked for existence
    # (test_api_documented_names_exist), full coverage is required of the binding and mpic.safety
    for mod in (mpic.safety,):
        for name in mod.__all__:
            if f"{mod.__name__}.{name}" not in sec:
                undocumented.append(f"{mod.__name__}.{name}")
    assert not undocumented, f"public but not documented in api.md: {undocumented}"


def test_api_documents_cpp_structs():
    """Every field of the C++ settings/input/output structs and of Limits is in api.md."""
    sec = _api_sections()
    text = (ROOT / "include" / "mpic" / "control" / "controller.hpp").read_text() + \
        (ROOT / "include" / "mpic" / "mpc" / "limits.hpp").read_text()
    missing = []
    for struct in ("MpicSettings", "MpicInput", "MpicOutput", "Limits"):
        body = re.search(rf"struct {struct} \{{(.*?)\n\}};", text, re.S).group(1)
        fields = set()
        for ln in body.splitlines():
            ln = ln.split("//")[0].strip()
            if not ln.endswith(";"):
                continue
            decl = ln[:-1].split("=")[0].strip()
            if "(" in decl or decl.startswith(("using", "static", "friend", "return")):
                continue
            m = re.match(r"^[\w:<>]+(?:\s+[\w:<>]+)*\s+(\w+(?:\s*,\s*\w+)*)$", decl)
            if m:
                fields |= {f.strip() for f in m.group(1).split(",")}
        documented = set(sec.get(f"mpic::{struct}", []))
        missing += [f"mpic::{struct}::{f}" for f in sorted(fields - documented)]
    assert not missing, f"C++ fields not documented in api.md: {missing}"


def test_api_documents_mpic_keywords():
    """Every keyword of mpic.MPIC(...) and MPIC.update(...) is in the MPIC section of api.md."""
    import mpic

    text = API.read_text(encoding="utf-8")
    section = text[text.index("### `mpic.MPIC`"):text.index("### `mpic.MpicOutput`")]
    for fn in (mpic.MPIC.__init__, mpic.MPIC.update):
        sig = fn.__doc__.splitlines()[0]
        names = [n for n in re.findall(r"(\w+)\s*:", sig) if n != "self"]
        assert names, sig
        missing = [n for n in names if f"`{n}`" not in section and f"{n}=" not in section]
        assert not missing, f"{fn.__qualname__}: {missing} not documented"
