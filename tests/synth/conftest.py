import functools

import pytest

from fuzzyh_batch.synth import Renderer, load_scenario

# a sensor without noise, blur or haze: what the geometry tests look at
CLEAN = {"camera": {"noise_k": 0.0, "fixed_pattern_k": 0.0, "blur_px": 0.0}, "scene": {"attenuation_length_m": 1e9}}


def clean(name: str, **changes):
    scn = load_scenario(name).with_overrides(duration_s=0.2, **CLEAN)
    return scn.with_overrides(**changes) if changes else scn


@pytest.fixture
def clean_scenario():
    """Make a shipped scenario clean: ``clean_scenario("hilly", camera={...})``."""
    return clean


@pytest.fixture(scope="module")
def ideal_paper_site():
    """paper-site on an ideal camera (no distortion, vibration, noise or blur) over an ideal
    plane (its 0.2 % rise from 600 m levelled)."""
    return Renderer(clean("paper-site", track={"profile": [{"from_m": 0, "grade_pct": 0}]}))


@functools.lru_cache(maxsize=None)
def _clean_renderer(name: str) -> Renderer:
    return Renderer(clean(name, camera={"bit_depth": 16}))


def _alone(name: str, person_id: int) -> Renderer:
    full = _clean_renderer(name)
    person = next(p for p, pid in zip(full.scenario.people, full.scenario.person_ids) if pid == person_id)
    return full.with_people([person.model_copy(update={"id": person_id})])


@pytest.fixture(scope="session")
def alone_person():
    """``alone_person(name, person_id)``: a clean 16-bit render of a shipped scenario with only
    that person, shared between tests (a 640x480 scene takes a tenth of a second to set up)."""
    return _alone
