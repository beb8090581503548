"""The binary-image cache of checked rule sets: same files load from the image, a changed
file is parsed again, a rule set with problems is never cached."""

from __future__ import annotations

from pathlib import Path

import pytest

from supervisor.errors import RuleError
from supervisor.model import Module
from supervisor.rules import RuleEngine, image_cache
from tests.test_rules_engine import tick_input


def test_same_rules_come_back_from_the_image_and_decide_the_same(rules_copy: Path) -> None:
    image_cache.clear()
    key = image_cache.cache_key(rules_copy, False)
    assert image_cache.load_image(key) is None
    with RuleEngine(rules_copy) as first:
        d1 = first.tick(tick_input(0.0, zone="emergency"))
        names = first.rule_names
    cached = image_cache.load_image(key)
    assert cached is not None and not cached[2].problems
    with RuleEngine(rules_copy) as second:
        assert second.rule_names == names
        d2 = second.tick(tick_input(0.0, zone="emergency"))
    assert (d1.module, d1.rule, d1.mode) == (d2.module, d2.rule, d2.mode)
    assert d1.module == Module.COLLISION_AVOIDANCE


def test_a_changed_file_is_parsed_again(rules_copy: Path) -> None:
    with RuleEngine(rules_copy):
        pass
    key = image_cache.cache_key(rules_copy, False)
    site = rules_copy / "zz-site.clp"
    site.write_text("(defrule site-extra (own (id ?i)) => (bind ?x ?i))\n")
    assert image_cache.cache_key(rules_copy, False) != key
    with RuleEngine(rules_copy) as engine:
        assert "site-extra" in engine.rule_names
    site.write_text("(defrule site-extra\n  (own (colour red))\n  =>)\n")
    with pytest.raises(RuleError, match=r"zz-site\.clp:2"):
        RuleEngine(rules_copy)


def test_rules_with_problems_are_never_cached(rules_copy: Path) -> None:
    (rules_copy / "zz-bad.clp").write_text("(defrule r\n  (own (colour red))\n  =>)\n")
    key = image_cache.cache_key(rules_copy, False)
    for _ in range(2):  # reported by a real parse each time
        with pytest.raises(RuleError, match=r"zz-bad\.clp:2"):
            RuleEngine(rules_copy)
    assert image_cache.load_image(key) is None


def test_no_writable_directory_only_costs_the_parse(rules_copy: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    image_cache.clear()
    cache = image_cache._current()
    monkeypatch.setattr(cache, "dir", rules_copy / "missing" / "dir")
    with RuleEngine(rules_copy) as engine:
        assert engine.tick(tick_input(0.0)).module == Module.FORMATION
    assert image_cache.load_image(image_cache.cache_key(rules_copy, False)) is None
    with RuleEngine(rules_copy) as engine:
        assert engine.tick(tick_input(0.0)).module == Module.FORMATION
