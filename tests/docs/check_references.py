#!/usr/bin/env python3
"""Every section and doc reference in the repository resolves to a file in the repository.

Scans the source and docs of the repository (`git ls-files` and the new files not ignored,
`git ls-files --others --exclude-standard`; without git, a walk of the tree; never web/node_modules,
third-party folders or build trees) for:

1. Method sections. "spec §5.4", "Spec §1.1-1.3", "spec §§6.3-6.4", "spec 9.2", "spec section 5.4",
   "section 8 of the spec", "§8 of the spec" and a bare "§6.2" mean a section of docs/method.md,
   which must have a heading carrying that number, e.g. "### §5.4 Algorithm (exact order)" (a range
   needs both ends).
2. Sections of another doc. "body-default.md §2" or "body-default.md section 2" need the heading
   "§2" in that doc.
3. Doc paths. Every path or name ending in .md (docs/training.md, models/README.md, ../README.md,
   architecture.md) must name a file: relative to the repository root or to the mentioning file, and
   a bare name may also be one in docs/. Files the programs write (GENERATED_MD), URLs and globs
   are not docs.

A reference may name a file that is new and not yet added to git (but not an ignored one). Each
failure is printed as file:line and what is missing; the exit status is 1 when anything fails.

    /usr/bin/python3 tests/docs/check_references.py [--root DIR] [--self-test]

--self-test checks the checker: with the heading of a cited section removed from docs/method.md (in
memory), and with probe comments naming a doc that does not exist and sections that do not exist, it
must report each of them as file:line, and nothing that resolves. It compares against the tree's own
result, so it proves the checker can fail whether or not the tree passes.
"""
import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

METHOD_DOC = "docs/method.md"
# This script: its examples and self-test probes are deliberately unresolved, so it is not scanned.
SELF = "tests/docs/check_references.py"

# Never scanned: third-party code and data, build trees.
SKIPPED_PARTS = {"node_modules", "third_party", "third-party", "thirdparty", "vendor", "external", ".git"}
SKIPPED_TOP_PREFIX = "build"
# Text formats worth reading; everything else (npz, png, safetensors, ...) is data.
TEXT_SUFFIXES = {".h", ".hpp", ".c", ".cc", ".cpp", ".cxx", ".inl", ".py", ".sh", ".cmake", ".txt", ".md",
                 ".js", ".mjs", ".ts", ".html", ".css", ".json", ".toml", ".yml", ".yaml", ".in", ".ini", ".cfg"}
TEXT_NAMES = {"CMakeLists.txt", "Dockerfile", "Makefile"}
# .md names of files the programs write (`robustcap benchmark -o DIR`), not docs of the repository.
GENERATED_MD = {"benchmark.md"}

NUM = r"\d+(?:\.\d+)*"
# The form without §: "spec 5.4", "spec, 5.4", "spec section 5.4", "specification 3.1", continued by
# "spec 6.4, 9.1" or "spec 3.1-3.2". (Every § is found by SECTION.)
SPEC_PLAIN = re.compile(r"\bspec(?:ification)?\b,?[ \t]+(?:sections?[ \t]+)?(?P<num>" + NUM + r")\b(?![\w.]*\.md)",
                        re.IGNORECASE)
# "section 8 of the spec", "sections 6.3 and 6.4 of the specification".
SPEC_AFTER = re.compile(r"\bsections?[ \t]+(?P<nums>" + NUM + r"(?:[ \t]*(?:,|-|–|and|to)[ \t]*" + NUM +
                        r")*)[ \t]+of[ \t]+the[ \t]+spec(?:ification)?\b", re.IGNORECASE)
PLAIN_MORE = re.compile(r"[ \t]*(?:,|/|-|–|and|to)[ \t]*§?(?P<num>\d+(?:\.\d+)+)\b")
# Any § reference, with an optional range end: "§1.1-1.3", "§5.4-§5.5".
SECTION = re.compile(r"§(?P<num>" + NUM + r")(?:[ \t]*[-–][ \t]*§?(?P<end>" + NUM + r"))?")
# A doc named right before a § reference: "body-default.md §2", "(`docs/x.md`, section §3)".
DOC_BEFORE = re.compile(r"(?P<doc>[\w./-]+\.md)[`'\")]*[ \t,]*(?:sections?[ \t]+)?$", re.IGNORECASE)
# "body-default.md section 2" (no §).
DOC_SECTION = re.compile(r"(?P<doc>[\w./-]+\.md)[`'\")]*,?[ \t]+sections?[ \t]+(?P<num>\d+(?:\.\d+)?)",
                         re.IGNORECASE)
# A path or a file name ending in .md.
MD_PATH = re.compile(r"(?P<path>(?:\.\.?/)*(?:[\w.-]+/)*[\w.-]*[\w-]\.md)(?![\w/-])")
HEADING = re.compile(r"^[ ]{0,3}#{1,6}[ \t]+§(?P<num>" + NUM + r")\b", re.MULTILINE)


def git_files(root: Path, *extra):
    out = subprocess.run(["git", "-C", str(root), "ls-files", "-z", *extra], check=True,
                         capture_output=True).stdout
    return [n for n in out.decode("utf-8", "replace").split("\0") if n]


def repository_files(root: Path):
    """(files to scan, files a reference may name): the tracked files and the new ones not yet added
    (not ignored ones), both; only the text ones are scanned. Without git, the files of the tree."""
    try:
        scanned = git_files(root) + git_files(root, "--others", "--exclude-standard")
        existing = scanned
    except (OSError, subprocess.CalledProcessError):
        scanned = []
        for dirpath, dirnames, filenames in os.walk(root):
            rel_dir = Path(dirpath).relative_to(root)
            dirnames[:] = [d for d in dirnames if d not in SKIPPED_PARTS
                           and not (rel_dir == Path(".") and d.startswith(SKIPPED_TOP_PREFIX))]
            scanned += [(rel_dir / f).as_posix() for f in filenames]
        existing = scanned

    def keep(name):
        p = Path(name)
        return (not any(part in SKIPPED_PARTS for part in p.parts)
                and not p.parts[0].startswith(SKIPPED_TOP_PREFIX) and (root / p).is_file())

    existing = {n for n in existing if keep(n)}
    scanned = [n for n in sorted(set(scanned)) if n in existing and n != SELF
               and (Path(n).suffix.lower() in TEXT_SUFFIXES or Path(n).name in TEXT_NAMES)]
    return scanned, existing


def line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def resolve_doc(existing, citing: str, doc: str):
    """The repository path `doc` names when written in file `citing`, or None."""
    if doc.startswith("/"):
        candidates = [doc.lstrip("/")]
    else:
        candidates = [os.path.normpath(os.path.join(os.path.dirname(citing), doc)), os.path.normpath(doc)]
        if "/" not in doc:
            candidates.append("docs/" + doc)
    return next((c for c in candidates if c in existing), None)


def check(root: Path, scanned, existing, overrides=None, counts=None):
    """(errors as 'file:line: message', the method sections cited). `overrides` maps a path to the
    text to use instead of the file's (the self-test's edits and probes); `counts`, a dict, gets the
    number of section references ('sections') and doc paths ('docs') checked."""
    counts = counts if counts is not None else {}
    counts.setdefault("sections", 0)
    counts.setdefault("docs", 0)
    overrides = overrides or {}
    existing = set(existing) | set(overrides)
    texts = {}

    def read(rel):
        if rel in overrides:
            return overrides[rel]
        if rel not in texts:
            try:
                texts[rel] = (root / rel).read_text(encoding="utf-8")
            except (UnicodeDecodeError, OSError):
                texts[rel] = None
        return texts[rel]

    sections = {}

    def sections_of(doc):
        if doc not in sections:
            text = read(doc) if doc in existing else None
            sections[doc] = {m.group("num") for m in HEADING.finditer(text)} if text else set()
        return sections[doc]

    errors, cited = [], set()
    if METHOD_DOC not in existing:
        errors.append(f"{METHOD_DOC}:1: missing; every 'spec §N' of the repository means its section §N")

    def want(rel, text, pos, doc, num, what):
        counts["sections"] += 1
        if doc == METHOD_DOC:
            cited.add(num)
        if num not in sections_of(doc):
            errors.append(f"{rel}:{line_of(text, pos)}: {what} has no heading '§{num}' in {doc}")

    for rel in sorted(set(scanned) | set(overrides)):
        text = read(rel)
        if not text:
            continue
        # 1 and 2: § references belong to the doc named just before them, else to the method.
        for m in SECTION.finditer(text):
            line_start = text.rfind("\n", 0, m.start()) + 1
            if rel.endswith(".md") and HEADING.match(text, line_start):
                continue  # a heading is a section, not a reference to one
            before = DOC_BEFORE.search(text, line_start, m.start())
            doc, what = METHOD_DOC, f"'§{m.group('num')}'"
            if before:
                doc = resolve_doc(existing, rel, before.group("doc"))
                if doc is None:
                    continue  # the path check below reports the doc itself
                what = f"'{before.group('doc')} §{m.group('num')}'"
            for num in filter(None, (m.group("num"), m.group("end"))):
                want(rel, text, m.start(), doc, num, what)
        for m in SPEC_PLAIN.finditer(text):
            nums, end = [m.group("num")], m.end()
            while more := PLAIN_MORE.match(text, end):
                nums.append(more.group("num"))
                end = more.end()
            for num in nums:
                want(rel, text, m.start(), METHOD_DOC, num, f"'{m.group(0).strip()}'")
        for m in SPEC_AFTER.finditer(text):
            for num in re.findall(NUM, m.group("nums")):
                want(rel, text, m.start(), METHOD_DOC, num, f"'{m.group(0).strip()}'")
        for m in DOC_SECTION.finditer(text):
            doc = resolve_doc(existing, rel, m.group("doc"))
            if doc is not None:
                want(rel, text, m.start(), doc, m.group("num"), f"'{m.group(0).strip()}'")
        # 3: doc paths.
        for m in MD_PATH.finditer(text):
            path = m.group("path")
            line_start = text.rfind("\n", 0, m.start()) + 1
            words = text[line_start:m.end()].split()
            word = words[-1] if words else path
            if "://" in word or "*" in word or Path(path).name in GENERATED_MD:
                continue
            counts["docs"] += 1
            if resolve_doc(existing, rel, path) is None:
                errors.append(f"{rel}:{line_of(text, m.start())}: '{path}' names no file of the repository")
    return errors, cited


def self_test(root: Path, scanned, existing) -> int:
    """0 when the checker reports a removed heading and every probe, each as file:line, and reports
    nothing that resolves. What the tree itself fails is the baseline, left out of the comparison
    (docs.EveryReferenceResolves reports it)."""
    failures = []
    baseline, cited = check(root, scanned, existing)
    baseline = set(baseline)
    if baseline:
        print(f"self-test: the tree has {len(baseline)} unresolved references of its own (not this test's "
              "concern; run without --self-test to list them)")
    if not cited:
        failures.append(f"no method section is cited anywhere, so removing one proves nothing")
    else:
        # A cited section loses its heading: reported, with the citing file:line.
        target = "5.4" if "5.4" in cited else sorted(cited)[0]
        method = (root / METHOD_DOC).read_text(encoding="utf-8")
        cut, n = re.subn(r"^[ ]{0,3}#{1,6}[ \t]+§" + re.escape(target) + r"\b.*\n", "", method, flags=re.MULTILINE)
        if n != 1:
            failures.append(f"expected one heading §{target} in {METHOD_DOC}, found {n}")
        else:
            errors, _ = check(root, scanned, existing, {METHOD_DOC: cut})
            new = [e for e in errors if e not in baseline]
            hits = [e for e in new if e.endswith(f"has no heading '§{target}' in {METHOD_DOC}")]
            if not hits or not all(re.match(r"[^:\s]+:\d+: ", h) for h in hits):
                failures.append(f"removing the heading §{target} was not reported as file:line: {new[:3]}")
            else:
                print(f"self-test: without the heading §{target}: {len(hits)} errors, e.g. {hits[0]}")
            others = [e for e in new if e not in hits]
            if others:
                failures.append(f"removing the heading §{target} also reported: {others[:3]}")
    # Probes: a missing doc, sections the method lacks in every form (a list's later item too),
    # another doc's sections, and forms that resolve (spec 6.4, 9.1; §1.1; §§6.3-6.4) and must not be
    # reported.
    probe = "tests/docs/probe.cpp"
    lines = ["// See docs/no-such-doc.md and spec §99.9.",
             "// spec 6.4, 9.1 and spec section 9.7; README.md §3; body-default.md section 7.",
             "// spec §1.1-1.99.",
             "// spec §§6.3-6.4; see section 98 of the spec and §97 of the specification.",
             "// spec 6.4, 96.1."]
    errors, _ = check(root, scanned, existing, {probe: "\n".join(lines) + "\n"})
    new = [e for e in errors if e not in baseline]
    expected = [f"{probe}:1: 'docs/no-such-doc.md' names no file", f"{probe}:1: '§99.9' has no heading",
                f"{probe}:2: 'spec section 9.7' has no heading '§9.7'", f"{probe}:2: 'README.md §3' has no heading",
                f"{probe}:3: '§1.1' has no heading '§1.99'",
                f"{probe}:4: 'section 98 of the spec' has no heading '§98'", f"{probe}:4: '§97' has no heading",
                f"{probe}:5: 'spec 6.4' has no heading '§96.1'"]
    if "docs/body-default.md" in existing:
        expected.append(f"{probe}:2: 'body-default.md section 7' has no heading '§7' in docs/body-default.md")
    for e in expected:
        if not any(got.startswith(e) for got in new):
            failures.append(f"not reported: {e}")
    for got in new:  # nothing else: "spec 6.4, 9.1", "§1.1" and "§§6.3-6.4" have their headings
        if not any(got.startswith(e) for e in expected):
            failures.append(f"reported although it resolves: {got}")
    if not failures:
        print(f"self-test: the probes gave the {len(expected)} expected errors, e.g. {expected[0]}")
    for f in failures:
        print("self-test FAILED: " + f)
    if not failures:
        print("self-test: passed")
    return 1 if failures else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=str(Path(__file__).resolve().parents[2]), help="repository root")
    parser.add_argument("--self-test", action="store_true", help="check that the checker catches a missing heading")
    args = parser.parse_args()
    root = Path(args.root).resolve()
    scanned, existing = repository_files(root)
    if args.self_test:
        return self_test(root, scanned, existing)
    counts = {}
    errors, cited = check(root, scanned, existing, counts=counts)
    for e in errors:
        print(e)
    summary = (f"{len(scanned)} files, {counts['sections']} section references ({len(cited)} distinct sections "
               f"of {METHOD_DOC}), {counts['docs']} doc paths")
    if errors:
        print(f"check_references: {summary}; {len(errors)} unresolved (a section needs a heading such as "
              "'### §5.4 Title', a doc path a file of the repository)")
        return 1
    print(f"check_references: {summary}; all resolve")
    return 0


if __name__ == "__main__":
    sys.exit(main())
