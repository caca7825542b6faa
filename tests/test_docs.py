"""The docs name what the code has."""

import re

from conftest import WS_ROOT
from rl_env.gym_adapters import GYM_IDS
from rl_env.registry import ENVIRONMENTS, option_specs


def test_domain_index_lists_every_name_with_its_options_and_gym_id():
    index = (WS_ROOT / "docs" / "domains" / "README.md").read_text()
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\| `(\w+)` \|.*$", index, re.M)}
    assert set(rows) == set(ENVIRONMENTS)
    for name, row in rows.items():
        for option in option_specs(name):
            if option != "seed":
                assert f"`{option}`" in row, f"{name}: option {option} missing from the docs"
        assert f"`{GYM_IDS[name]}`" in row
        assert f"| {ENVIRONMENTS[name].max_steps} |" in row


def test_relative_links_resolve():
    for page in (WS_ROOT / "docs").rglob("*.md"):
        for target in re.findall(r"\]\(([^)#:]+)\)", page.read_text()):
            assert (page.parent / target).exists(), f"{page.name}: broken link {target}"
