"""The policy-kind and action-map registries: a user's own entry is found by name."""

from __future__ import annotations

import numpy as np
import pytest

from f1_marl.drivers.policies import RandomPolicy
from f1_marl.drivers.specs import (
    POLICY_KINDS,
    Driver,
    PolicySpecError,
    parse_spec,
    policy_usage,
    register_policy_kind,
    resolve,
)
from f1_marl.scenario import load_scenario


@pytest.fixture
def custom_kind():
    def make(arg, car, scenario, *, spec, **ctx):
        return Driver(spec, car, RandomPolicy(int(arg) if arg else 0))

    register_policy_kind(
        "mine", make, "a test's own driver", argument="optional", usage="mine[:SEED]"
    )
    yield "mine"
    POLICY_KINDS.pop("mine")


def test_a_registered_policy_kind_parses_and_resolves(custom_kind) -> None:
    assert parse_spec("mine:7") == ("mine", "7")
    assert "mine[:SEED]" in policy_usage()
    driver = resolve("mine:7", "A", load_scenario("default", mesh_n=40))
    assert driver.spec == "mine:7" and driver.car == "A" and not driver.is_replay
    action = driver.policy(np.zeros(3), {})
    assert action.shape == (4,)
    with pytest.raises(PolicySpecError, match="already registered"):
        register_policy_kind("mine", lambda *a, **k: None, "again")


def test_unknown_kind_lists_the_registry(custom_kind) -> None:
    with pytest.raises(PolicySpecError, match="unknown kind 'bogus'.*'mine'"):
        parse_spec("bogus")
    with pytest.raises(PolicySpecError, match="takes no argument"):
        register_policy_kind("plain", lambda *a, **k: None, "no argument")
        try:
            parse_spec("plain:x")
        finally:
            POLICY_KINDS.pop("plain")


def test_builtin_kinds_and_action_maps_are_registered() -> None:
    assert tuple(POLICY_KINDS)[:4] == ("nash", "stackelberg", "refined", "single")
    actions = pytest.importorskip("f1_marl.rl.actions")  # SB3
    assert tuple(actions.ACTION_MAPS) == ("env", "pedal", "line", "racing", "plan")
    assert [actions.action_size(m) for m in actions.ACTION_MAPS] == [4, 3, 3, 3, 3]
    assert actions.action_map("racing").settings is not None
    assert actions.action_map("plan").settings is not None


def test_a_registered_action_map_converts(monkeypatch) -> None:
    actions = pytest.importorskip("f1_marl.rl.actions")  # SB3
    entry = actions.ActionMap("half", 4, lambda a, obs, line: a / 2, "half of the env's")
    monkeypatch.setitem(actions.ACTION_MAPS, "half", entry)
    out = actions.to_env_actions(np.ones((2, 4)) * 3, "half")  # clipped, then halved
    np.testing.assert_array_equal(out, np.full((2, 4), 0.5))
    assert actions.action_size("half") == 4
    with pytest.raises(actions.ActionMapError, match="already registered"):
        actions.register_action_map(entry)
