"""Mask fitting: target loading, the loss and its reported figures, the three methods, outputs, resume, CLI.

Everything runs on the stand-in stripe-mask generator and its analytic proxy (tests/mask_standins.py)
with the cheap stand-in perceptual loss, at 32² or 48², so no test builds VGG19 or renders a PPTBF.
"""

import json

import numpy as np
import pytest
import torch
from PIL import Image

from diffproxy.cli import main
from diffproxy.errors import CheckpointError, DiffproxyError, ImageError, ParamError
from diffproxy.maskfit import MaskLoss, ProxyOptions, coverage_error, fit_mask, load_mask, mask_target
from diffproxy.search import time_to_reach
from diffproxy.search.history import records_to_json
from diffproxy.maskfit.methods import proxy_adam
from diffproxy.maskfit.problem import MaskProblem, OutOfTime
from diffproxy.proxy.evaluate import evaluate_proxy, mask_iou
from conftest import TICK
from mask_standins import MASK_STRIPES, AnalyticMaskProxy, StandInMaskStripes
from proxy_standins import AnalyticStripesProxy, StandInPerceptual

pytestmark = pytest.mark.usefixtures("standin_generators")   # stand-ins registered per module

TRUE = {"threshold": 0.4, "count": 3, "horizontal": True}
SMALL = ProxyOptions(samples=12, batch=8, restarts=2, steps=30, real_every=10)


@pytest.fixture(scope="module")
def perceptual():
    return StandInPerceptual()


@pytest.fixture(scope="module")
def target():
    return MASK_STRIPES.render(TRUE, 32)


def _fit(target, perceptual, **kw):
    kw = {"method": "cmaes", "time_budget": 0.5, "generator": MASK_STRIPES, "perceptual": perceptual,
          "proxy": AnalyticMaskProxy(16), "options": SMALL, "progress": False, **kw}
    return fit_mask(target, **kw)


def _png(path, array):
    Image.fromarray(array).save(path)
    return path


# -- targets ------------------------------------------------------------------------------------

def test_all_black_all_white_tiny_and_missing_masks_are_clear_errors(tmp_path):
    with pytest.raises(ImageError, match="all black.*no foreground"):
        load_mask(_png(tmp_path / "black.png", np.zeros((40, 40), np.uint8)))
    with pytest.raises(ImageError, match="all white.*no background"):
        load_mask(_png(tmp_path / "white.png", np.full((40, 40), 255, np.uint8)))
    with pytest.raises(ImageError, match="20×20: too small"):
        load_mask(_png(tmp_path / "tiny.png", np.eye(20, dtype=np.uint8) * 255))
    with pytest.raises(ImageError, match="does not exist"):
        load_mask(tmp_path / "nope.png")
    with pytest.raises(ImageError, match="all white after centre-cropping"):   # the black is cropped away
        mask_target(np.concatenate([np.zeros((40, 10)), np.ones((40, 40)), np.zeros((40, 10))], 1), "strip")


def test_alpha_is_the_mask_over_one_colour_and_composited_over_many(tmp_path, capsys):
    rgba = np.zeros((40, 40, 4), np.uint8)
    rgba[..., 3] = 0
    rgba[10:30, 10:30, 3] = 255            # black (constant colour) square on transparency
    m = load_mask(_png(tmp_path / "cut.png", rgba))
    assert m.mask[0, 0, 10:30, 10:30].all() and m.mask.sum() == 400
    assert "alpha channel is the mask" in capsys.readouterr().err
    rgba[10:30, 10:20, :3] = 255           # now half white, half black under the opaque square
    m = load_mask(_png(tmp_path / "mixed.png", rgba))
    assert m.mask.sum() == 200             # composited onto black: only the white half is foreground
    assert "composited onto black" in m.notices[0]


def test_non_binary_16bit_non_square_and_large_masks_get_notices(tmp_path):
    ramp = np.tile(np.linspace(0, 1, 64), (48, 1))
    m = mask_target(ramp, "ramp")
    assert any("not binary" in n and "thresholded at 0.5" in n for n in m.notices)
    assert any("centre-cropped to 48×48" in n for n in m.notices)
    assert set(m.mask.unique().tolist()) == {0.0, 1.0} and m.res == 48
    img16 = (np.tile(np.arange(80) >= 40, (80, 1)) * 65535).astype(np.uint16)
    m = load_mask(_png(tmp_path / "deep.png", img16), max_res=32)
    assert m.res == 32 and abs(m.coverage - 0.5) < 1e-6
    assert any("area-averaged from 80² to the 32² working resolution" in n for n in m.notices)
    assert not any("not binary" in n for n in m.notices)
    assert m.at(16).shape[-1] == 16 and 0 < float(m.at(16).mean()) < 1


# -- loss and reported figures ------------------------------------------------------------------

def test_iou_coverage_and_loss_on_known_masks(perceptual):
    left = torch.zeros(1, 1, 32, 32)
    left[..., :16] = 1
    top = torch.zeros(1, 1, 32, 32)
    top[..., :16, :] = 1
    quarter = left * top
    assert mask_iou(left, left).item() == 1.0
    assert mask_iou(left, top).item() == pytest.approx(1 / 3)
    assert mask_iou(torch.zeros(1, 4), torch.zeros(1, 4)).item() == 1.0
    assert coverage_error(quarter, left).item() == pytest.approx(0.25)
    assert coverage_error(top, left).item() == 0.0
    loss = MaskLoss(perceptual, left)
    s = loss.score(torch.cat([left, top, quarter]))
    assert s["loss"][0] == pytest.approx(0.0, abs=1e-7) and (s["loss"][1:] > 0).all()
    assert s["iou"].tolist() == pytest.approx([1.0, 1 / 3, 0.5])
    assert s["coverage_error"].tolist() == pytest.approx([0.0, 0.0, 0.25])


def test_evaluate_proxy_reports_iou_for_mask_generators_only():
    figures, _ = evaluate_proxy(AnalyticMaskProxy(16), n=8)
    assert 0.7 < figures["iou"] <= 1.0
    figures, _ = evaluate_proxy(AnalyticStripesProxy(16), n=4)
    assert "iou" not in figures


# -- methods ------------------------------------------------------------------------------------

def test_evaluate_scores_each_parameter_set_once_and_stops_at_the_budget(target, perceptual):
    m = mask_target(target, "t")
    problem = MaskProblem(MASK_STRIPES, m, MaskLoss(perceptual, m.mask), budget=1e-9, progress=False)
    a = MASK_STRIPES.space.normalize(TRUE)
    b = a.copy()
    b[1] += 0.01                       # rounds to the same count: the same mask
    losses = problem.evaluate(np.stack([a, b, a]), "test")   # the first evaluation always happens
    assert len(problem.history) == 1 and losses.tolist() == [losses[0]] * 3
    assert problem.best.iou == 1.0 and problem.start[0] == pytest.approx((m.coverage - 0.1) / 0.8)
    with pytest.raises(OutOfTime):
        problem.evaluate(problem.start, "test")
    assert len(problem.history) == 1


def test_proxy_adam_reduces_the_proxy_loss_and_moves_free_parameters_only(target, perceptual, ticking_clock):
    m = mask_target(target, "t")
    problem = MaskProblem(MASK_STRIPES, m, MaskLoss(perceptual, m.mask), budget=10.0, progress=False)
    proxy = AnalyticMaskProxy(32)
    start = MASK_STRIPES.space.normalize(dict(TRUE, threshold=0.75))
    state = {"theta": [start.tolist()]}
    assert proxy_adam(problem, proxy, MaskLoss(perceptual, m.mask), state, ProxyOptions(steps=40, lr=0.02,
                                                                                    real_every=20), "cpu") == "steps"
    losses = [r.loss for r in problem.history if r.kind == "proxy"]
    assert len(losses) == 40 and losses[-1] < 0.5 * losses[0]
    moved = np.array(state["best"][0]) - start
    assert moved[0] < -0.1 and moved[2] == 0.0            # threshold falls towards 0.4; the fixed one stays
    assert state["step"] == 39 and any(r.phase == "adam" for r in problem.history if r.kind == "real")


def test_proxy_method_finds_the_mask_and_scores_the_final_theta_for_real(target, perceptual, ticking_clock):
    r = _fit(target, perceptual, method="proxy", time_budget=20.0)
    assert r.iou == 1.0 and r.params["count"] == 3 and r.params["horizontal"] is True
    assert r.stopped == "steps"
    phases = {(h.phase, h.kind) for h in r.history}
    assert {("init", "proxy"), ("init", "real"), ("adam", "proxy"), ("final", "real")} <= phases
    assert time_to_reach(r.history, r.loss) <= r.seconds and time_to_reach(r.history, -1.0) == float("inf")


def test_proxy_method_stops_at_the_budget(target, perceptual, ticking_clock):
    short = _fit(target, perceptual, method="proxy", time_budget=0.3, options=ProxyOptions(steps=10 ** 6))
    assert short.stopped == "budget" and short.seconds <= 0.3 + 20 * TICK


@pytest.mark.parametrize("method", ["cmaes", "powell"])
def test_gradient_free_methods_respect_the_budget(target, perceptual, method, ticking_clock):
    r = _fit(target, perceptual, method=method, time_budget=0.4)
    assert 0.4 - 20 * TICK <= r.seconds <= 0.4 + 20 * TICK or r.stopped == "converged"
    assert r.history and all(h.kind == "real" for h in r.history)
    assert all(a.best >= b.best for a, b in zip(r.history, r.history[1:]))   # best so far never rises
    assert r.stopped == "budget" if method == "cmaes" else r.stopped in ("budget", "converged")
    assert r.loss == min(h.loss for h in r.history) and r.evaluations == len(r.history)


def test_proxy_of_another_space_is_refused(target, perceptual):
    with pytest.raises(CheckpointError, match="does not share the parameter space"):
        _fit(target, perceptual, method="proxy", proxy=AnalyticStripesProxy(16))
    with pytest.raises(ParamError, match="time budget"):
        _fit(target, perceptual, time_budget=0)
    with pytest.raises(ParamError, match="unknown method"):
        _fit(target, perceptual, method="adam")


# -- outputs, folders, resume ---------------------------------------------------------------------

def test_outputs_are_written_and_params_reload(tmp_path, target, perceptual):
    out = tmp_path / "fit"
    r = _fit(target, perceptual, method="powell", out_dir=out)
    for f in ("params.json", "mask.png", "mask_2x.png", "target.png", "overlay.png", "history.csv",
              "loss_curve.png", "fit.json", "report.html", "run.json"):
        assert (out / f).is_file(), f
    assert MASK_STRIPES.space.validate(json.loads((out / "params.json").read_text())) == r.params
    assert Image.open(out / "mask_2x.png").size == (64, 64) and Image.open(out / "mask.png").size == (32, 32)
    assert len((out / "history.csv").read_text().splitlines()) == len(r.history) + 1
    html = (out / "report.html").read_text()
    assert "standin-filters" in html and "overlay.png" in html and "count" in html
    assert json.loads((out / "fit.json").read_text())["iou"] == r.iou


def test_folder_holding_another_fit_is_refused_unless_resumed_or_forced(tmp_path, target, perceptual):
    out = tmp_path / "fit"
    first = _fit(target, perceptual, out_dir=out)
    with pytest.raises(DiffproxyError, match="already holds a run"):
        _fit(target, perceptual, out_dir=out)
    with pytest.raises(DiffproxyError, match="different run.*method"):
        _fit(target, perceptual, out_dir=out, method="powell", resume=True)
    again = _fit(target, perceptual, out_dir=out, resume=True)       # complete: nothing is redone
    assert again.params == first.params and again.history == first.history
    _fit(target, perceptual, out_dir=out, method="powell", force=True)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(DiffproxyError, match="not empty"):
        _fit(target, perceptual, out_dir=tmp_path / "other")


class InterruptOnce(StandInMaskStripes):
    """The stand-in generator, with a Ctrl-C arriving during its `after`-th render."""

    def __init__(self, after):
        self.renders, self.after = 0, after

    def _render(self, p, res, seed):
        self.renders += 1
        if self.renders == self.after:
            raise KeyboardInterrupt
        return super()._render(p, res, seed)


@pytest.mark.parametrize("method", ["cmaes", "proxy", "powell"])
def test_interrupted_fit_keeps_what_exists_and_resumes(tmp_path, target, perceptual, method, ticking_clock):
    out = tmp_path / "fit"
    with pytest.raises(KeyboardInterrupt):
        _fit(target, perceptual, method=method, out_dir=out, time_budget=1.0, generator=InterruptOnce(4))
    state = json.loads((out / "run.json").read_text())
    assert state["status"] == "interrupted" and len(state["progress"]["history"]) >= 3
    assert (out / "params.json").is_file() and (out / "report.html").is_file()
    before = state["progress"]["history"]
    r = _fit(target, perceptual, method=method, out_dir=out, time_budget=1.0, resume=True)
    assert r.status == "complete" and records_to_json(r.history[:len(before)]) == before and len(r.history) > len(before)
    assert all(a.seconds <= b.seconds for a, b in zip(r.history, r.history[1:]))


class Killed(BaseException):
    """What SIGKILL leaves behind: no handler runs, so only the checkpoints already written are on disk."""


class KilledOnce(InterruptOnce):
    def _render(self, p, res, seed):
        if self.renders + 1 == self.after:
            raise Killed
        return super()._render(p, res, seed)


@pytest.mark.parametrize("method, after", [("cmaes", 12), ("proxy", 3), ("powell", 12)])
def test_killed_fit_resumes_from_its_last_checkpoint(tmp_path, target, perceptual, method, after, monkeypatch,
                                                     ticking_clock):
    import diffproxy.maskfit.problem as problem_module

    monkeypatch.setattr(problem_module, "CHECKPOINT_SECONDS", 0.0)
    out = tmp_path / "fit"
    with pytest.raises(Killed):
        _fit(target, perceptual, method=method, out_dir=out, time_budget=1.0, generator=KilledOnce(after))
    state = json.loads((out / "run.json").read_text())
    assert state["status"] == "running" and state["progress"]["state"]    # a checkpoint, never a clean end
    before = state["progress"]["history"]
    r = _fit(target, perceptual, method=method, out_dir=out, time_budget=1.0, resume=True)
    assert r.status == "complete" and records_to_json(r.history[:len(before)]) == before and len(r.history) > len(before)


class ProxyKilledOnce(AnalyticMaskProxy):
    """The analytic proxy, with the process killed during its `after`-th forward pass."""

    def __init__(self, after):
        super().__init__(16)
        self.calls, self.after = 0, after

    def forward(self, theta):
        self.calls += 1
        if self.calls == self.after:
            raise Killed
        return super().forward(theta)


def test_proxy_adam_killed_mid_run_resumes_to_the_uninterrupted_fit(tmp_path, target, perceptual, monkeypatch,
                                                                     ticking_clock):
    """Adam's snapshot leaves with the history rows: resuming after a kill between two saves repeats
    no step and skips none, so the fit ends as one that was never killed."""
    import diffproxy.maskfit.problem as problem_module

    monkeypatch.setattr(problem_module, "CHECKPOINT_SECONDS", 40 * TICK)   # a save every few Adam steps
    whole = _fit(target, perceptual, method="proxy", out_dir=tmp_path / "whole", time_budget=100.0)
    out = tmp_path / "fit"
    with pytest.raises(Killed):     # the init search takes two forward passes; Adam step 17 is killed
        _fit(target, perceptual, method="proxy", out_dir=out, time_budget=100.0, proxy=ProxyKilledOnce(2 + 17))
    saved = json.loads((out / "run.json").read_text())["progress"]
    assert 0 < saved["state"]["optimiser"]["meta"]["step"] < 17       # the kill came after a save, mid-Adam
    r = _fit(target, perceptual, method="proxy", out_dir=out, time_budget=100.0, resume=True)

    def rows(history):
        return [(h.step, h.phase, h.kind, h.loss, h.best, dict(h.terms)) for h in history]

    assert r.params == whole.params and rows(r.history) == rows(whole.history)
    assert not (out / "checkpoints").exists()    # one save path: run.json


def test_proxy_adam_interrupted_in_a_real_evaluation_resumes_to_the_uninterrupted_fit(tmp_path, target, perceptual,
                                                                                      ticking_clock):
    """A Ctrl-C inside a step (here during Adam's periodic real evaluation) saves the state before that
    step, without the step's rows: the resumed fit writes them once, as one never interrupted."""
    whole = _fit(target, perceptual, method="proxy", out_dir=tmp_path / "whole", time_budget=1.0)
    out = tmp_path / "fit"
    with pytest.raises(KeyboardInterrupt):
        _fit(target, perceptual, method="proxy", out_dir=out, time_budget=1.0, generator=InterruptOnce(3))
    assert "optimiser" in json.loads((out / "run.json").read_text())["progress"]["state"]   # inside Adam
    r = _fit(target, perceptual, method="proxy", out_dir=out, time_budget=1.0, resume=True)

    def rows(history):
        return [(h.step, h.phase, h.kind, h.loss, h.best) for h in history]

    assert r.params == whole.params and rows(r.history) == rows(whole.history)


def test_a_fit_holding_an_old_proxy_adam_state_is_refused_with_one_line(tmp_path, target, perceptual, ticking_clock):
    out = tmp_path / "fit"
    with pytest.raises(KeyboardInterrupt):
        _fit(target, perceptual, method="proxy", out_dir=out, time_budget=1.0, generator=InterruptOnce(4))
    state = json.loads((out / "run.json").read_text())
    theta = state["progress"]["state"]["theta"]
    state["progress"]["state"] = {"phase": "adam", "theta": theta, "step": 5, "adam": {"step": 5.0}}   # as before
    (out / "run.json").write_text(json.dumps(state))
    with pytest.raises(CheckpointError, match="saved Adam state was written by an earlier version"):
        _fit(target, perceptual, method="proxy", out_dir=out, time_budget=1.0, resume=True)
    state["progress"]["state"] = {"phase": "adam", "theta": theta}      # the moments in a file of their own
    (out / "run.json").write_text(json.dumps(state))
    (out / "checkpoints").mkdir()
    (out / "checkpoints" / "proxy_adam.safetensors").write_bytes(b"")
    with pytest.raises(CheckpointError, match="saved Adam state was written by an earlier version"):
        _fit(target, perceptual, method="proxy", out_dir=out, time_budget=1.0, resume=True)


def test_cmaes_state_off_the_bounds_resumes(tmp_path, target, perceptual, monkeypatch, ticking_clock):
    """The saved strategy's mean lies outside [0, 1] (its own coordinates): resuming must accept it."""
    from diffproxy.search import ResumableCMA

    out = tmp_path / "fit"
    with pytest.raises(KeyboardInterrupt):
        _fit(target, perceptual, out_dir=out, time_budget=1.0, generator=InterruptOnce(10))
    state = json.loads((out / "run.json").read_text())
    cma_state = state["progress"]["state"]["cma"]
    es = ResumableCMA.restore(cma_state)
    for _ in range(25):                                  # drive the mean past the lower bound
        xs = es.ask()
        es.tell(xs, (xs + 0.5).sum(axis=1))
    assert min(es.state()["mean"]) < 0.0
    state["progress"]["state"]["cma"] = es.state()
    (out / "run.json").write_text(json.dumps(state))
    restored = []
    real_restore = ResumableCMA.restore.__func__
    monkeypatch.setattr(ResumableCMA, "restore", classmethod(lambda cls, st: restored.append(real_restore(cls, st))
                                                             or restored[-1]))
    r = _fit(target, perceptual, out_dir=out, time_budget=1.5, resume=True)
    assert r.status == "complete" and len(r.history) > len(state["progress"]["history"])
    assert len(restored) == 1 and restored[0].told[:len(es.told)] == es.told    # the strategy it left, continued


# -- command line -------------------------------------------------------------------------------

def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    black = _png(tmp_path / "black.png", np.zeros((40, 40), np.uint8))
    assert main(["fit-mask", str(black), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "all black" in err and len(err.strip().splitlines()) == 1
    good = _png(tmp_path / "good.png", (np.tile(np.arange(40) >= 20, (40, 1)) * 255).astype(np.uint8))
    assert main(["fit-mask", str(good), "-o", str(tmp_path / "o"), "--time-budget", "0"]) == 2
    assert "time budget" in capsys.readouterr().err
