"""Which AO method, at which tier, the ``ao`` layer runs: the fastest setting whose
expected error on this frame is within the requested tier's budget, from the measured
error-vs-time model.

The model (``ao_measured.MODEL``, derived from the bench by ``gilayers_dev/ao_model.py``)
gives, per method and preset tier, the MAE against Cycles measured where screen space
sees the whole hemisphere, and the seconds per output pixel of the method's own passes
(the G-buffer excluded: every method's frame, and the choice itself, draws it). The
rule, for a frame of ``pixels`` output pixels whose measured unseen fraction is ``f``
(``passes/offscreen.py``):

1. Every (method, tier) pair is a candidate: a tier is a setting of the method, and a
   lower tier of a better method may meet a higher tier's budget for less time. Its
   MAE is its measured MAE, plus ``f`` for a screen-space method (what it cannot see
   may be missing occlusion, up to ``f`` of it: the bound ``offscreen`` argues); its
   seconds its seconds per pixel times ``pixels``. A method whose tier is pinned
   (``<method>.preset``, or it is also requested by name and so shared) has that
   tier's candidate only.
2. A screen-space candidate is ruled out when ``f`` is above ``bias_limit`` (the
   threshold the warnings use): it is then likely biased, whatever its average error
   elsewhere.
3. The budget is the requested tier's (``MODEL["budgets"]``: Cycles' AO pass at the
   tier's sample count). Of the candidates not ruled out and within it, the fastest is
   chosen; when none is within it, the one with the lowest expected MAE.

Why per frame, not held over an animation: a shot whose camera walks into a room
crosses from frames where screen space is right to frames where it is 0.3 too light;
holding the first frame's choice keeps that bias for the rest of the shot, holding a
ray-traced choice makes every open frame several times slower, and neither can be
known before the frames are measured. A switch between methods changes the AO by
about their difference in error (a few hundredths in the open), far less than the
bias it avoids; each frame's report says what ran, and ``ao.method`` pins one method
for a shot that must not switch.
"""

from __future__ import annotations

from dataclasses import dataclass

from .ao_measured import MODEL


@dataclass(frozen=True)
class Estimate:
    """One candidate on this frame: ``mae`` and ``seconds`` expected, ``unseen_added``
    the part of ``mae`` the unseen fraction adds, and why it cannot be chosen
    (``ruled_out``, empty when it can)."""

    method: str
    tier: str
    mae: float
    seconds: float
    screen_space: bool
    unseen_added: float
    ruled_out: str = ""

    def report(self, verdict: str = "") -> dict:
        entry = {"method": self.method, "tier": self.tier, "expected_mae": round(self.mae, 5),
                 "expected_seconds": round(self.seconds, 4), "screen_space": self.screen_space}
        if self.screen_space:
            entry["unseen_added"] = round(self.unseen_added, 5)
        if self.ruled_out:
            entry["ruled_out"] = self.ruled_out
        elif verdict:
            entry["not_chosen"] = verdict
        return entry


@dataclass(frozen=True)
class Choice:
    method: str
    method_tier: str  # the tier the method runs at
    tier: str  # the requested quality
    budget: float
    unseen_fraction: float
    why: str
    candidates: tuple[Estimate, ...]
    by: str = "auto"  # or the setting that named the method

    @property
    def pick(self) -> Estimate:
        return next(c for c in self.candidates if (c.method, c.tier) == (self.method, self.method_tier))

    def line(self) -> str:
        """The one line the CLI prints and the panel shows."""
        return f"ao: {self.method} {self.method_tier} ({self.why})"

    def verdict(self, c: Estimate) -> str:
        """Why a candidate that was not ruled out was not chosen."""
        if (c.method, c.tier) == (self.method, self.method_tier):
            return ""
        if self.by != "auto":
            return f"not the method {self.by} names"
        pick = self.pick
        if c.mae > self.budget and pick.mae <= self.budget:
            return f"over the budget {self.budget:.4f}"
        if c.mae >= pick.mae and c.seconds >= pick.seconds:
            return f"dominated by {pick.method} {pick.tier}: no lower MAE, no faster"
        if pick.mae <= self.budget:
            return f"within the budget, slower than {pick.method} {pick.tier}"
        return f"higher expected MAE than {pick.method} {pick.tier}"

    def report(self) -> dict:
        return {"method": self.method, "method_tier": self.method_tier, "by": self.by, "why": self.why,
                "tier": self.tier, "budget_mae": round(self.budget, 5),
                "unseen_fraction": round(self.unseen_fraction, 4),
                "candidates": [c.report(self.verdict(c)) for c in self.candidates], "line": self.line()}


def methods() -> tuple[str, ...]:
    """The methods the model has numbers for: the ``ao`` layer's candidates."""
    return tuple(MODEL["methods"])


def is_screen_space(method: str) -> bool:
    return bool(next(iter(MODEL["methods"][method].values()))["screen_space"])


def estimate(method: str, tier: str, pixels: int, unseen_fraction: float, bias_limit: float) -> Estimate:
    measured = MODEL["methods"][method][tier]
    screen_space = bool(measured["screen_space"])
    added = unseen_fraction if screen_space else 0.0
    ruled_out = ""
    if screen_space and unseen_fraction > bias_limit:
        ruled_out = f"likely biased: unseen fraction {unseen_fraction:.2f} > {bias_limit:g}"
    return Estimate(method, tier, measured["mae"] + added, measured["seconds_per_pixel"] * pixels, screen_space,
                    added, ruled_out)


def choose(tier: str, pixels: int, unseen_fraction: float, bias_limit: float, pinned: dict[str, str] | None = None,
           forced: str | None = None, by: str = "auto") -> Choice:
    """The choice for a frame: ``tier`` the requested quality (its budget), ``pinned``
    method -> the one tier it may run at, ``forced`` a method named by the user (it
    runs at its pinned tier, else the requested one)."""
    pinned = pinned or {}
    budget = MODEL["budgets"][tier]["mae"]
    candidates = tuple(estimate(m, t, pixels, unseen_fraction, bias_limit)
                       for m, tiers in MODEL["methods"].items() for t in tiers if pinned.get(m, t) == t)
    if forced is not None:
        pick = next(c for c in candidates if c.method == forced and c.tier == pinned.get(forced, tier))
        return Choice(forced, pick.tier, tier, budget, unseen_fraction, f"set by {by}; expected MAE {pick.mae:.3f}, "
                      f"{pick.seconds:.3g} s", candidates, by)
    usable = [c for c in candidates if not c.ruled_out] or list(candidates)
    within = [c for c in usable if c.mae <= budget]
    if within:
        pick = min(within, key=lambda c: (c.seconds, c.mae))
        why = (f"fastest within the {tier} budget MAE {budget:.4f}: expected {pick.mae:.4f} in {pick.seconds:.3g} s")
        others = sorted((c for c in within if c.method != pick.method), key=lambda c: c.seconds)
        if others:
            why += f", next {others[0].method} {others[0].tier} {others[0].seconds:.3g} s"
    else:
        pick = min(usable, key=lambda c: (c.mae, c.seconds))
        why = (f"none within the {tier} budget MAE {budget:.4f}: lowest expected MAE {pick.mae:.4f}, "
               f"{pick.seconds:.3g} s")
    if pick.tier != tier:
        why += f"; runs at its {pick.tier} preset"
    if any(c.ruled_out for c in candidates):
        why += f"; screen space ruled out, {unseen_fraction:.0%} of the AO hemisphere unseen > {bias_limit:.0%}"
    else:
        why += f"; unseen fraction {unseen_fraction:.3f}"
    return Choice(pick.method, pick.tier, tier, budget, unseen_fraction, why, candidates, by)
