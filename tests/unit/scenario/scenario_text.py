"""Helpers of the scenario tests: a scenario file's text parsed, or its one-line error."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.contract.errors import ConfigError
from bench.scenario.format import Scenario, parse_scenario


def parse(text: str) -> Scenario:
    """The scenario of a file's text (named s.toml in errors)."""
    return parse_scenario(text, Path("s.toml"))


def error_of(text: str) -> str:
    """The ConfigError a malformed text gives; it must be one line."""
    with pytest.raises(ConfigError) as info:
        parse(text)
    message = str(info.value)
    assert "\n" not in message
    return message
