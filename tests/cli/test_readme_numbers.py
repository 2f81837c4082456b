"""README.md's numbers are measurements: tools/readme_numbers.py reruns the commands behind the
short ones (plans, the command line) and finds every claim in the README and equal to them.
The flight claims (`--long`) take minutes each and are rerun by hand."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import readme_numbers  # noqa: E402


def test_short_readme_numbers_match_the_commands():
    short = [c for c in readme_numbers.CLAIMS if not c.long]
    assert len(short) >= 4
    problems, _ = readme_numbers.check(readme_numbers.README.read_text(encoding="utf-8"), short)
    assert problems == []


def test_a_wrong_number_is_found_and_rewritten():
    claim = next(c for c in readme_numbers.CLAIMS if c.name == "row-12 module segments")
    text = "... splits panels into segments (a 1.7 m module needs 9). ..."
    problems, fixed = readme_numbers.check(text, [claim])
    assert problems and "README says ['9']" in problems[0]
    assert fixed == text.replace("needs 9", f"needs {claim.measure()[0]}")
    assert readme_numbers.check(fixed, [claim])[0] == []
    # the long claims are found in the README as it is
    text = readme_numbers.README.read_text(encoding="utf-8")
    for c in readme_numbers.CLAIMS:
        assert c.regex().search(text) or "`" in c.pattern, c.name
