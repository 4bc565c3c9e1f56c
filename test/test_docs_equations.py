"""docs/equations.md and docs/modelling-choices.md stay true to the code (fast, no ROS).

* every ``file:function`` named in equations.md exists (parsed with ast, not imported);
* every test ``file::test`` named in either document exists;
* every thesis equation, table and figure cited under ``wheelchair_ros/`` appears in equations.md;
* every citation of a modelling-choices.md section in the repository names a section it has.
"""

import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
EQUATIONS = ROOT / "docs" / "equations.md"
CHOICES = ROOT / "docs" / "modelling-choices.md"
CODE_REF = re.compile(r"`(wheelchair_ros/[\w/]+\.py):([\w.]+)`")
TEST_REF = re.compile(r"`(?:test/)?(test_\w+\.py)::(\w+)`")  # modelling-choices.md leaves out test/
NUMBER = re.compile(r"\d+\.\d+")
# "Eq. 6.14-6.31", "Eq. 6.24 / 6.30", "Tables 4.2 and 4.3", "Figures 9.5-9.9": every number written
LIST = r"\s*(\d+\.\d+(?:\s*(?:[-\u2013,/]|and)\s*\d+\.\d+)*)"
CITES = {"Eq.": re.compile(r"\b(?:Eqs?\.|Equations?)" + LIST),
         "Table": re.compile(r"\bTables?" + LIST),
         "Figure": re.compile(r"\b(?:Figures?|Figs?\.)" + LIST)}


def _cited(text: str, kind: str) -> set[str]:
    return {n for m in CITES[kind].finditer(text) for n in NUMBER.findall(m.group(1))}


def _defined(path: pathlib.Path, qualname: str) -> bool:
    """True when ``qualname`` (``f``, ``C`` or ``C.m``) is a def or class in the module at ``path``."""
    body = ast.parse(path.read_text()).body
    for part in qualname.split("."):
        found = [n for n in body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
                 and n.name == part]
        if not found:
            return False
        body = found[0].body
    return True


def _slug(heading: str) -> str:
    """GitHub's anchor for a markdown heading."""
    return re.sub(r"\s+", "-", re.sub(r"[^\w\s-]", "", heading.strip().lower()))


def test_every_mapped_function_exists():
    refs = CODE_REF.findall(EQUATIONS.read_text())
    assert len(refs) > 50
    missing = [f"{f}:{q}" for f, q in sorted(set(refs)) if not (ROOT / f).is_file() or not _defined(ROOT / f, q)]
    assert not missing, f"equations.md names functions that do not exist: {missing}"


@pytest.mark.parametrize("doc", [EQUATIONS, CHOICES], ids=lambda p: p.name)
def test_every_named_test_exists(doc):
    refs = TEST_REF.findall(doc.read_text())
    assert refs
    missing = [f"{f}::{t}" for f, t in sorted(set(refs)) if not (ROOT / "test" / f).is_file()
               or not _defined(ROOT / "test" / f, t)]
    assert not missing, f"{doc.name} names tests that do not exist: {missing}"


@pytest.mark.parametrize("kind", sorted(CITES))
def test_every_cited_equation_table_and_figure_is_mapped(kind):
    mapped = _cited(EQUATIONS.read_text(), kind)
    missing = {}
    for path in sorted((ROOT / "wheelchair_ros").rglob("*.py")):
        for n in _cited(path.read_text(), kind) - mapped:
            missing.setdefault(f"{kind} {n}", []).append(str(path.relative_to(ROOT)))
    assert not missing, f"cited under wheelchair_ros/ but not in docs/equations.md: {missing}"


def test_every_modelling_choice_citation_names_a_section():
    anchors = {_slug(m.group(1)) for m in re.finditer(r"^##+ (.+)$", CHOICES.read_text(), re.M)}
    cited = {}
    for top in ("wheelchair_ros", "test", "config", "bench", "tools", "docs", "README.md", "launch"):
        base = ROOT / top
        for path in ([base] if base.is_file() else sorted(p for p in base.rglob("*") if p.is_file())):
            if path.suffix not in {".py", ".md", ".yaml", ".yml", ".cfg", ".txt", ".xml"}:
                continue
            for anchor in re.findall(r"modelling-choices\.md#([\w-]+)", path.read_text(errors="replace")):
                cited.setdefault(anchor, []).append(str(path.relative_to(ROOT)))
    assert len(cited) >= 10
    unknown = {a: where for a, where in cited.items() if a not in anchors}
    assert not unknown, f"citations of sections modelling-choices.md does not have: {unknown}"
