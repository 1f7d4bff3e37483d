"""The repository stands alone: every document it cites is inside it, every cited section exists.

Checked over every tracked text file (``git ls-files``):

* no reference to a document outside the repository: the builders' shared folder one level up, absolute
  paths (a home or work directory), or a relative path whose ``../`` climbs above the repository root;
* every document named by file name (``DESIGN.md``, ``paper/DEVIATIONS.md`` ...) is a tracked file;
* every section citation resolves: ``SPEC §3.7``, ``SPEC §2 b``, ``SPEC §2 h-j``, ``SPEC §7 item 4``,
  ``SPEC §3.3-3.9``, lists such as ``SPEC §2 b, k, w, ee`` or ``SPEC §2 t, §5.2``, the same forms for
  ``DESIGN``, ``DEVIATIONS``, ``METHOD`` and ``REPRODUCTION``, and ``paper §2.2.1`` against the list of
  the paper's sections in ``docs/SPEC.md``. Sections and items are parsed from the documents' headings
  and numbered lists, never from a list kept here;
* every "§" names its document: a bare ``§4.2`` is allowed only inside the document it refers to, or in
  a Markdown table column headed by the document's name (``| SPEC |``, ``| paper |``).

And the code says why, not when: no "issue N" citation in ``lib/``, ``benchmarks/`` or ``notebooks/``
(the repository holds no tracker such numbers point to; the history lives in git), and every public
module-level function and class of ``lib/`` has a docstring (DESIGN.md, "Conventions").
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SPEC = "docs/SPEC.md"

#: Citation name -> the repository document it means. "paper" resolves to the paper's section list
#: in docs/SPEC.md ("The paper").
DOCUMENTS = {
    "SPEC": SPEC,
    "DESIGN": "docs/DESIGN.md",
    "DEVIATIONS": "paper/DEVIATIONS.md",
    "METHOD": "paper/METHOD.md",
    "REPRODUCTION": "paper/REPRODUCTION.md",
    "paper": SPEC,
}

SEC = r"\d+(?:\.\d+)*"
#: A lettered decision item: one letter, or the same letter twice (a … z, aa … ee).
ITEM = r"(?:(?P<dbl>[a-z])(?P=dbl)|[a-z])"
NAMED = re.compile(r"\b(SPEC|DESIGN|DEVIATIONS|METHOD|REPRODUCTION|[Pp]aper)(?:\.md)?[ \t\n#:*]*§\s?(?=\d)")
REF = re.compile(
    rf"(?P<sec>{SEC})"
    rf"(?:(?P<itemsep> )(?P<item>(?:(?P<d1>[a-z])(?P=d1)|[a-z]))(?![\w'’]))?"
    rf"(?:[-–](?:(?P<rsec>{SEC})|(?P<ritem>(?:(?P<d2>[a-z])(?P=d2)|[a-z]))(?![\w'’])))?"
    rf"(?:,? item (?P<num>\d+))?"
)
MORE_REF = re.compile(r"[ \t]*[,;/]?\s*(?:and\s+)?§\s?(?=\d)")
MORE_ITEM = re.compile(rf"[ \t]*,[ \t]*(?P<item>{ITEM})(?![\w'’-])")
ANY_SECTION_SIGN = re.compile(rf"§\s?(?={SEC})")
HEADING = re.compile(r"^#{1,6}\s+(?P<title>.+?)\s*$")
NUMBERED_HEADING = re.compile(rf"^(?P<sec>{SEC})\.?(?:\s|$)")
ITEM_HEADING = re.compile(rf"^(?P<item>{ITEM})\.\s")
LIST_ITEM = re.compile(r"^(?P<num>\d+)\.\s")
PAPER_SECTION = re.compile(rf"^- §(?P<sec>{SEC})\s")

#: References to files that are not part of the repository.
OUTSIDE = re.compile(r"\.\./shared\b|(?<![\w.~-])/(?:work|home|Users|root|mnt)/")
OUTSIDE_HINT = re.compile(r"/(?:work|home|Users|root|mnt)/")
PARENT_PATH = re.compile(r"(?<![\w.])((?:\.\./)+)")
#: A heading or phrase cited by name: DESIGN.md, "Every buffer has the same face"; DESIGN.md ``results/``.
QUOTED = re.compile(r'\b(SPEC|DESIGN|DEVIATIONS|METHOD|REPRODUCTION)(?:\.md)?[,:]?[ \t]+(?:"([^"\n]+)"|``([^`\n]+)``)')
DOCUMENT_NAME = re.compile(r"(?<![\w-])((?:[\w.-]+/)*[A-Z][A-Z0-9_]*\.md)\b")


@dataclass
class DocIndex:
    """Sections of one Markdown document: numbered headings, lettered items, numbered list entries."""

    sections: set[str] = field(default_factory=set)
    items: dict[str, set[str]] = field(default_factory=dict)  # section -> {"a", "b", ..., "item 3", ...}
    headings: list[str] = field(default_factory=list)
    paper: set[str] = field(default_factory=set)  # "- §n title" entries under a heading "The paper"


@dataclass(frozen=True)
class Citation:
    """One cited section: doc "SPEC", section "2", item "b" (or "item 3"), maybe the end of a range."""

    doc: str
    section: str
    item: str | None
    line: int
    range_end: tuple[str, str | None] | None = None

    def __str__(self) -> str:
        return f"{self.doc} §{self.section}" + (f" {self.item}" if self.item else "")


def parse_document(text: str) -> DocIndex:
    """Index the headings and numbered lists of a Markdown text (fenced code blocks are skipped)."""
    index, current, in_paper, fenced = DocIndex(), None, False, False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            continue
        if fenced:
            continue
        if m := HEADING.match(line):
            title = m["title"]
            index.headings.append(title)
            in_paper = title.strip().lower() == "the paper"
            if n := NUMBERED_HEADING.match(title):
                current = n["sec"]
                index.sections.add(current)
            elif (i := ITEM_HEADING.match(title)) and current is not None:
                index.items.setdefault(current, set()).add(i["item"])
            continue
        if in_paper and (p := PAPER_SECTION.match(line)):
            index.paper.add(p["sec"])
        elif current is not None and (li := LIST_ITEM.match(line)):
            index.items.setdefault(current, set()).add(f"item {li['num']}")
    return index


def _ref(m: re.Match, doc: str, text: str) -> Citation:
    """The citation of one REF match. A lone "a" followed by a word is the article, not item a."""
    section, item = m["sec"], m["item"]
    if item == "a" and not m["ritem"] and re.match(r"[ \t]+[A-Za-z]", text[m.end("item"):m.end("item") + 2]):
        item = None
    if m["num"]:
        item = f"item {m['num']}"
    end = None
    if m["rsec"]:
        end = (m["rsec"], None)
    elif m["ritem"]:
        end = (section, m["ritem"])
    return Citation(doc, section, item, text.count("\n", 0, m.start()) + 1, end)


def find_citations(text: str, own_doc: str | None = None) -> tuple[list[Citation], list[tuple[int, str]]]:
    """All section citations of a text, and the "§" signs that name no document.

    Args:
        text: a file's text.
        own_doc: the citation name of the document the text is (bare "§n" there is its own section).

    Returns:
        (citations, unattributed): unattributed holds (line, snippet) of each "§n" with no document.
    """
    citations: list[Citation] = []
    covered: set[int] = set()
    if "§" not in text:
        return citations, []

    def scan(start: int, doc: str) -> None:
        pos = start
        while m := REF.match(text, pos):
            citation = _ref(m, doc, text)
            citations.append(citation)
            pos = m.end()
            if citation.item and not citation.item.startswith("item"):
                while (more := MORE_ITEM.match(text, pos)) and more["item"] != "a":
                    line = text.count("\n", 0, more.start()) + 1
                    citations.append(Citation(doc, citation.section, more["item"], line))
                    pos = more.end()
            nxt = MORE_REF.match(text, pos)
            if not nxt:
                return
            covered.add(text.index("§", pos))
            pos = nxt.end()

    for m in NAMED.finditer(text):
        doc = "paper" if m[1].lower() == "paper" else m[1]
        covered.add(text.rindex("§", 0, m.end()))
        scan(m.end(), doc)
    for sign, default in _table_cells(text):
        if sign not in covered:
            covered.add(sign)
            scan(sign + 1 + (text[sign + 1] == " "), default)
    unattributed = []
    for m in ANY_SECTION_SIGN.finditer(text):
        if m.start() in covered or text.startswith("- §", m.start() - 2):
            continue  # cited already, or an entry "- §n title" of the paper's section list
        if own_doc is not None:
            covered.add(m.start())
            scan(m.end(), own_doc)
            continue
        line = text.count("\n", 0, m.start()) + 1
        unattributed.append((line, text[max(0, m.start() - 30):m.end() + 10].replace("\n", " ")))
    return citations, unattributed


def _table_cells(text: str) -> list[tuple[int, str]]:
    """Offsets of "§" signs in Markdown table columns headed by a document name, with that name."""
    names = {name.lower(): name for name in DOCUMENTS}
    found, header, offset = [], None, 0
    lines = text.split("\n")
    for i, line in enumerate(lines):
        if line.startswith("|"):
            cells = line.strip().strip("|").split("|")
            if header is None and i + 1 < len(lines) and re.match(r"^\|[\s:|-]+\|?\s*$", lines[i + 1]):
                header = [names.get(c.strip().lower()) for c in cells]
            elif header is not None:
                col_start = offset + line.index("|") + 1
                for col, cell in enumerate(cells):
                    doc = header[col] if col < len(header) else None
                    if doc is not None:
                        found += [(col_start + j, doc) for j, ch in enumerate(cell) if ch == "§"]
                    col_start += len(cell) + 1
        else:
            header = None
        offset += len(line) + 1
    return found


def citation_error(c: Citation, indexes: dict[str, DocIndex | None]) -> str | None:
    """Why a citation does not resolve, or None when it does."""
    path = DOCUMENTS[c.doc]
    index = indexes.get(path)
    if index is None:
        return f"cites {c} but {path} is not in the repository"
    if c.doc == "paper":
        ends = [c.section] + ([c.range_end[0]] if c.range_end else [])
        missing = [s for s in ends if s not in index.paper]
        return f"cites paper §{missing[0]}, which the paper's section list in {SPEC} lacks" if missing else None
    for section, item in [(c.section, c.item), *([c.range_end] if c.range_end else [])]:
        if section not in index.sections:
            return f"cites {c.doc} §{section}, but {path} has no heading numbered {section}"
        if item is not None and item not in index.items.get(section, set()):
            label = item if item.startswith("item ") else f"item {item}"
            return f"cites {c.doc} §{section} {item}, but section {section} of {path} has no {label}"
    return None


def quoted_errors(text: str, documents: dict[str, str]) -> list[str]:
    """Headings ("...") or phrases (``...``) cited from a document that the document does not hold.

    Args:
        text: the citing text.
        documents: repository path -> text of the cited documents that exist.
    """
    problems: list[str] = []
    if not any(name in text for name in DOCUMENTS if name != "paper"):
        return problems
    for m in QUOTED.finditer(text):
        path = DOCUMENTS[m[1]]
        body = documents.get(path)
        line = text.count("\n", 0, m.start()) + 1
        if body is None:
            problems.append(f"line {line}: cites {m[1]} but {path} is not in the repository")
        elif m[2] is not None and not any(m[2] in h for h in parse_document(body).headings):
            problems.append(f'line {line}: cites {m[1]} "{m[2]}", but no heading of {path} says so')
        elif m[3] is not None and m[3] not in body:
            problems.append(f"line {line}: cites {m[1]} ``{m[3]}``, which {path} does not contain")
    return problems


def tracked_files() -> list[str]:
    """``git ls-files`` of the checkout (the tests are skipped outside a git checkout, e.g. an sdist)."""
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        pytest.skip(f"the documentation checks need a git checkout of the repository ({err})")
    return [p for p in out.splitlines() if (ROOT / p).is_file()]


def read_text(path: str) -> str | None:
    """A tracked file's text, or None for a binary file."""
    data = (ROOT / path).read_bytes()
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def outside_references(path: str, text: str) -> list[str]:
    """References in ``text`` (the file at repository path ``path``) to files outside the repository."""
    if "../" not in text and not OUTSIDE_HINT.search(text):
        return []  # the regexes below are slow on large numeric CSVs; most files have nothing to find
    problems = [f"{path}:{text.count(chr(10), 0, m.start()) + 1}: {m[0]!r}" for m in OUTSIDE.finditer(text)]
    depth = len(Path(path).parent.parts)
    for m in PARENT_PATH.finditer(text):
        if m[1].count("../") > depth:
            line = text.count("\n", 0, m.start()) + 1
            problems.append(f"{path}:{line}: {text[m.start():m.start() + 40]!r} climbs above the repository root")
    return problems


def missing_documents(path: str, text: str, tracked: set[str]) -> list[str]:
    """Document names (``FOO.md``, ``dir/FOO.md``) in ``text`` that are no tracked file."""
    if ".md" not in text:
        return []
    names = {Path(p).name for p in tracked}
    problems = []
    for m in DOCUMENT_NAME.finditer(text):
        ref = m[1]
        here = (Path(path).parent / ref).as_posix()
        if ref in tracked or here in tracked or ("/" not in ref and ref in names):
            continue
        problems.append(f"{path}:{text.count(chr(10), 0, m.start()) + 1}: {ref} is not in the repository")
    return problems


@pytest.fixture(scope="module")
def corpus() -> dict[str, str]:
    """Every tracked text file but this one, whose synthetic examples are wrong on purpose."""
    me = Path(__file__).resolve().relative_to(ROOT).as_posix()
    texts = {p: read_text(p) for p in tracked_files() if p != me}
    return {p: t for p, t in texts.items() if t is not None}


@pytest.fixture(scope="module")
def indexes(corpus) -> dict[str, DocIndex | None]:
    return {path: parse_document(corpus[path]) if path in corpus else None for path in set(DOCUMENTS.values())}


def _own_doc(path: str) -> str | None:
    return next((name for name, p in DOCUMENTS.items() if p == path and name != "paper"), None)


# --- the repository ------------------------------------------------------------------------------------


def test_no_tracked_file_refers_outside_the_repository(corpus):
    problems = [p for path, text in corpus.items() for p in outside_references(path, text)]
    assert not problems, "references to files outside the repository (cite docs/ or paper/ instead):\n" + "\n".join(
        problems
    )


def test_every_named_document_is_in_the_repository(corpus):
    tracked = set(corpus) | set(tracked_files())
    problems = [p for path, text in corpus.items() for p in missing_documents(path, text, tracked)]
    assert not problems, "documents named but not in the repository:\n" + "\n".join(problems)


def test_every_section_citation_resolves(corpus, indexes):
    problems, count = [], 0
    for path, text in corpus.items():
        citations, _ = find_citations(text, _own_doc(path))
        count += len(citations)
        problems += [f"{path}:{c.line}: {err}" for c in citations if (err := citation_error(c, indexes))]
    assert not problems, "section citations that do not resolve:\n" + "\n".join(problems)
    assert count > 400, f"only {count} citations found: the scanner no longer recognises the citation forms"


def test_every_heading_cited_by_name_exists(corpus):
    documents = {p: corpus[p] for p in set(DOCUMENTS.values()) if p in corpus}
    problems = [f"{path}: {e}" for path, text in corpus.items() for e in quoted_errors(text, documents)]
    assert not problems, "headings cited by name that the document lacks:\n" + "\n".join(problems)


def test_every_section_sign_names_its_document(corpus):
    problems = [
        f"{path}:{line}: ...{snippet}... (write 'SPEC §n' or 'paper §n')"
        for path, text in corpus.items()
        for line, snippet in find_citations(text, _own_doc(path))[1]
    ]
    assert not problems, "'§' without the document it cites:\n" + "\n".join(problems)


def test_spec_says_what_spec_means_and_holds_the_decisions(corpus, indexes):
    head = corpus[SPEC][:1500]
    assert '"SPEC §n"' in head and "docs/SPEC.md" in head, "docs/SPEC.md must say at its top that it is SPEC"
    spec = indexes[SPEC]
    assert len(spec.items["2"]) >= 31 and {"a", "ee"} <= spec.items["2"], spec.items.get("2")
    assert {"8.1", "8.13", "3.0", "3.13"} <= spec.sections
    assert {"2.2.1", "3.2", "4.4"} <= spec.paper


def test_readme_layout_describes_the_layout(corpus):
    layout = corpus["README.md"].split("## Layout", 1)[1].split("\n## ", 1)[0]
    for room in ("lib/curiosity_replay", "notebooks/", "paper/", "figures/", "docs/", "tests/", ".ci/"):
        assert room in layout, f"README's Layout section does not describe {room}"


# --- the code says why, not when ---------------------------------------------------------------------------

#: "issue 12", "Issue #3", "issues 4 and 5": a citation of a tracker this repository does not hold.
ISSUE_CITATION = re.compile(r"\b[Ii]ssues?\s*#?\s*\d+")
#: The folders whose files must not cite issues, and the suffixes of the text files among them.
NO_HISTORY_DIRS = ("lib", "benchmarks", "notebooks")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".ipynb"}


def issue_citations(path: str, text: str) -> list[str]:
    """``path:line: excerpt`` for each issue citation in ``text``; a notebook is read cell by cell (its JSON
    source cells, lines counted within the cell)."""
    if path.endswith(".ipynb"):
        cells = json.loads(text).get("cells", [])
        sources = [(f"{path} cell {i}", "".join(c.get("source", ""))) for i, c in enumerate(cells)]
    else:
        sources = [(path, text)]
    return [f"{where}:{src.count(chr(10), 0, m.start()) + 1}: {src[max(m.start() - 30, 0):m.end() + 10]!r}"
            for where, src in sources for m in ISSUE_CITATION.finditer(src)]


def _no_history_files() -> list[Path]:
    """Every text file under :data:`NO_HISTORY_DIRS` on disk (tracked or not yet), caches and hidden folders aside."""
    out = []
    for top in NO_HISTORY_DIRS:
        for f in sorted((ROOT / top).rglob("*")):
            parts = f.relative_to(ROOT).parts
            if (f.is_file() and f.suffix in TEXT_SUFFIXES
                    and not any(p.startswith(".") or p == "__pycache__" or p.endswith(".egg-info") for p in parts)):
                out.append(f)
    return out


def test_no_issue_numbers_in_the_code():
    files = _no_history_files()
    assert any(f.name == "report.py" for f in files) and any(f.suffix == ".ipynb" for f in files), "scan sees nothing"
    problems = [p for f in files for p in issue_citations(f.relative_to(ROOT).as_posix(), f.read_text())]
    assert not problems, ("issue numbers in the code: say why in the present tense and keep the history in git:\n"
                          + "\n".join(problems))


@pytest.mark.parametrize("text, found", [
    ("# the controls of issue 12", True),
    ("(Issue #3)", True),
    ("issues 4 and 5", True),
    ("issue12", True),
    ("the issue is that", False),
    ("tissue 3", False),
    ("see SPEC §2 t", False),
])
def test_issue_citation_pattern(text, found):
    assert bool(issue_citations("lib/x.py", text)) is found


def test_issue_citations_are_found_in_notebook_source_cells():
    nb = json.dumps({"cells": [{"cell_type": "markdown", "source": ["# title\n", "ok"]},
                               {"cell_type": "code", "source": ["x = 1\n", "y = 2  # issue 7\n"]}]})
    assert issue_citations("notebooks/n.ipynb", nb) == ["notebooks/n.ipynb cell 1:2: 'x = 1\\ny = 2  # issue 7\\n'"]


def test_every_public_function_and_class_of_lib_has_a_docstring():
    missing = []
    for f in sorted((ROOT / "lib").rglob("*.py")):
        for node in ast.parse(f.read_text()).body:
            if (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
                    and not node.name.startswith("_") and ast.get_docstring(node) is None):
                missing.append(f"{f.relative_to(ROOT).as_posix()}:{node.lineno}: {node.name}")
    assert not missing, "public functions and classes without a docstring:\n" + "\n".join(missing)


# --- the checker on synthetic examples -----------------------------------------------------------------

SYNTHETIC_SPEC = """# Spec

## The paper

- §2 Methods
- §2.2.1 Detection

## 2. Decisions

### a. First
### b. Second
### ee. Last

## 3. Algorithms

### 3.7 Detector

```
1. not an item: inside a code block
## 9. not a heading either
```

## 7. Metrics

1. one
2. two
"""


def _errors(text: str, own_doc: str | None = None) -> list[str]:
    indexes = {path: parse_document(SYNTHETIC_SPEC) if path == SPEC else None for path in DOCUMENTS.values()}
    citations, unattributed = find_citations(text, own_doc)
    return [e for c in citations if (e := citation_error(c, indexes))] + [s for _, s in unattributed]


def test_parse_document_reads_headings_items_and_lists():
    index = parse_document(SYNTHETIC_SPEC)
    assert index.sections == {"2", "3", "3.7", "7"}
    assert index.items == {"2": {"a", "b", "ee"}, "7": {"item 1", "item 2"}}
    assert index.paper == {"2", "2.2.1"}


@pytest.mark.parametrize("good", [
    "SPEC §2 a", "(SPEC §2 b, ee)", "SPEC §3.7", "SPEC §2 a-b", "SPEC §2 a–ee", "SPEC §3-3.7",
    "SPEC §7 item 2", "SPEC §7, item 1", "SPEC §2 a / §3.7", "(SPEC §2 b; §3.7)", "SPEC §2 b, §3.7",
    "SPEC\n#: §3.7 sizes", "SPEC §3.7 a rolling std", "paper §2.2.1", "Paper §2", "SPEC §2 a, paper §2",
    "| x | SPEC |\n|---|---|\n| y | §2 b, §3.7 |",
])
def test_checker_accepts_good_citations(good):
    assert _errors(good) == []


@pytest.mark.parametrize("bad, why", [
    ("SPEC §9", "no heading numbered 9"),
    ("SPEC §3.8 detector", "no heading numbered 3.8"),
    ("SPEC §2 c", "no item c"),
    ("SPEC §2 zz", "no item zz"),
    ("SPEC §2 b, k", "no item k"),
    ("SPEC §2 a-c", "no item c"),
    ("SPEC §3.7-3.9", "no heading numbered 3.9"),
    ("SPEC §7 item 3", "no item 3"),
    ("SPEC §3.7 / §4", "no heading numbered 4"),
    ("SPEC §3.7, §4", "no heading numbered 4"),
    ("SPEC §3 a)", "no item a"),
    ("paper §2.3", "lacks"),
    ("METHOD §1", "paper/METHOD.md is not in the repository"),
    ("see §3.7 for why", "see §3.7"),
    ("| x | paper |\n|---|---|\n| y | §2 b |\n\nthen §2 a", "then §2 a"),
])
def test_checker_rejects_bad_citations(bad, why):
    errors = _errors(bad)
    assert errors and why in " ".join(errors), errors


def test_bare_sections_inside_the_document_are_its_own():
    assert _errors("as in §3.7 and §2 b", own_doc="SPEC") == []
    assert "no heading numbered 5" in " ".join(_errors("as in §5", own_doc="SPEC"))


@pytest.mark.parametrize("text, path, found", [
    # The literals are split so that `git grep` for them finds nothing in the repository either.
    ("see ../" "shared/SPEC.md", "README.md", True),
    ("open('/wo" "rk/shared/DESIGN.md')", "lib/x.py", True),
    ("cd /home/me/repo", "tests/t.py", True),
    ('load("../paper/profiles/smoke")', "tests/test_config.py", False),
    ('load("../../paper/x")', "tests/test_config.py", True),
    ("a/b/work/c and https://example.org/work/x", "README.md", False),
])
def test_outside_references(text, path, found):
    assert bool(outside_references(path, text)) is found


def test_quoted_headings():
    docs = {"docs/DESIGN.md": "# D\n\n## 4.1 Every buffer has the same face\n\nflow: ``a -> b``\n"}
    assert quoted_errors('(DESIGN.md, "Every buffer has the same face"; DESIGN.md: ``a -> b``)', docs) == []
    assert "no heading" in " ".join(quoted_errors('DESIGN.md, "Buffers: one storage"', docs))
    assert "does not contain" in " ".join(quoted_errors("DESIGN.md ``results/``", docs))
    assert "not in the repository" in " ".join(quoted_errors('METHOD.md, "x"', docs))


def test_missing_documents():
    tracked = {"README.md", "docs/SPEC.md", "paper/DEVIATIONS.md"}
    assert missing_documents("lib/x.py", "see SPEC.md, paper/DEVIATIONS.md and README.md", tracked) == []
    assert missing_documents("lib/x.py", "see METHOD.md", tracked)
    assert missing_documents("lib/x.py", "see paper/SPEC.md", tracked)
