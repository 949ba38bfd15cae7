"""The documentation's parameter tables (docs/model.md section 9) against the package: every
field of ``PlantParams``, ``DscGains``, ``LinePreviewGains`` and the high-fidelity options is listed once, with
its default, so the documentation cannot drift from the code."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

import pneumri

DOCS = Path(__file__).resolve().parents[1] / "docs"
ROW = re.compile(r"^\| `(?P<field>[A-Za-z_0-9]+)` \| (?P<value>[^|]+) \|")


def table(heading: str) -> dict[str, float]:
    """``field -> default`` of the table under the ``### {heading}`` heading of model.md."""
    text = (DOCS / "model.md").read_text(encoding="utf-8")
    start = text.index(f"### {heading}")
    end = text.find("\n#", start + 1)
    rows: dict[str, float] = {}
    for line in text[start : end if end > 0 else None].splitlines():
        m = ROW.match(line)
        if m:
            assert m["field"] not in rows, f"{m['field']} listed twice under {heading}"
            rows[m["field"]] = float(m["value"].strip())
    return rows


@pytest.mark.parametrize(
    ("heading", "defaults"),
    [
        ("Plant: `pneumri.PlantParams`", pneumri.PlantParams().to_dict()),
        ("Controller: `pneumri.DscGains`", pneumri.DscGains().to_dict()),
        ("Controller: `pneumri.LinePreviewGains`", pneumri.LinePreviewGains().to_dict()),
        ("High-fidelity plant", pneumri.HIFI_DEFAULTS),
    ],
)
def test_parameter_tables_list_every_field_with_its_default(heading, defaults):
    rows = table(heading)
    assert set(rows) == set(defaults), (
        f"missing {set(defaults) - set(rows)}, extra {set(rows) - set(defaults)}"
    )
    for name, value in defaults.items():
        if math.isinf(value):
            assert rows[name] == value, name
        else:
            # The tables give 3-4 significant digits.
            assert rows[name] == pytest.approx(value, rel=2e-3, abs=1e-12), name


def test_the_docs_cite_no_document_outside_the_repository():
    for page in DOCS.glob("*.md"):
        text = page.read_text(encoding="utf-8")
        for spec in ("MODEL", "SCENARIOS"):  # the external spec files users never see
            assert f"{spec}.md" not in text, page.name
