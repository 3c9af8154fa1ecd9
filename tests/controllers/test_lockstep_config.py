"""The overrun limit for a lockstep simulated arm (a late tick pauses its physics) vs hardware defaults."""

from types import SimpleNamespace

from controllers.config import LOCKSTEP_MAX_CONSECUTIVE_MISSES, ControllerConfig, controller_config_for


def test_lockstep_arm_without_a_config_gets_the_lockstep_overrun_limit():
    cfg = controller_config_for(SimpleNamespace(config=SimpleNamespace(step_on_command=True)), None)
    assert cfg.safety.max_consecutive_misses == LOCKSTEP_MAX_CONSECUTIVE_MISSES > ControllerConfig().safety.max_consecutive_misses
    # everything else stays the default
    assert cfg.model_copy(update={"safety": ControllerConfig().safety}) == ControllerConfig()


def test_explicit_configs_and_non_lockstep_arms_are_left_alone():
    mine = ControllerConfig()
    assert controller_config_for(SimpleNamespace(config=SimpleNamespace(step_on_command=True)), mine) is mine
    assert controller_config_for(SimpleNamespace(config=SimpleNamespace(step_on_command=False)), None) is None
    assert controller_config_for(SimpleNamespace(config=SimpleNamespace()), None) is None  # e.g. a real arm driver
