"""The documents a clone holds: the README guides (at most about 200 lines) and every link in it
and in docs/ resolves inside the clone, to a file that is there and, with an anchor, to one of
its headings."""

import re

from conftest import ROOT

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def test_the_readme_is_a_guide_of_at_most_200_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


def test_every_link_of_the_readme_and_the_docs_resolves_inside_the_clone():
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    checked = 0
    for doc in docs:
        for target in LINK.findall(doc.read_text()):
            if re.match(r"[a-z]+://", target) or target.startswith("mailto:"):
                continue  # outside the clone: not ours to check here
            path, _, frag = target.partition("#")
            dest = (doc.parent / path).resolve() if path else doc
            checked += 1
            if not dest.exists() or ROOT.resolve() not in dest.parents:
                broken.append(f"{doc.name}: {target}")
            elif frag and dest.suffix == ".md":
                headings = {anchor(h) for h in re.findall(r"(?m)^#+ (.+)$", dest.read_text())}
                if frag not in headings:
                    broken.append(f"{doc.name}: {target} (no such heading)")
    assert checked > 10
    assert not broken, broken
