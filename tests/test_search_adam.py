"""run_adam's batched starts: a best per row, a stop before a step, a hook per evaluation, resume."""

import math

import pytest
import torch

from diffproxy.search import FileStore, run_adam

TARGETS = torch.tensor([[0.2], [0.9]])


def _problem(start):
    theta = torch.tensor(start, requires_grad=True)

    def losses():
        rows = ((theta - TARGETS) ** 2).sum(dim=1)
        return {"total": rows.sum(), "rows": rows}

    return theta, losses


def test_each_row_keeps_its_own_best_not_the_best_sum():
    # row 0 starts near its optimum and overshoots it (a large rate); row 1 descends from far away
    theta, losses = _problem([[0.15], [0.0]])
    seen, points = [], []

    def tracked():
        points.append(theta.detach().clone())
        return losses()

    out = run_adam("rows", [theta], tracked, lambda: theta.clamp_(0, 1), 12, 0.3, best_per_row=True,
                   after_evaluation=lambda step, best, values: seen.append((step, values["rows"].detach().clone())),
                   kind="real")
    assert [s for s, _ in seen] == list(range(13))
    rows = torch.stack([v for _, v in seen]).double()
    assert out.best_rows == rows.min(dim=0).values.tolist()
    steps = rows.argmin(dim=0).tolist()
    assert steps[1] != steps[0] == int(rows.sum(dim=1).argmin())   # row 1 is best at another step than the sum
    for r, k in enumerate(steps):                                     # each row holds its own best point
        assert torch.equal(theta[r].detach(), points[k][r])
    assert out.best_loss == pytest.approx(float(rows.sum(dim=1).min()), rel=1e-6)   # summed in float32


def test_every_record_says_what_the_caller_rendered_through():
    theta, losses = _problem([[0.5], [0.5]])
    out = run_adam("kinds", [theta], losses, lambda: theta.clamp_(0, 1), 3, 0.05, best_per_row=True, kind="exact")
    assert [h.kind for h in out.history] == ["exact"] * 4


def test_before_step_ends_the_run_with_its_reason():
    theta, losses = _problem([[0.5], [0.5]])
    out = run_adam("stop", [theta], losses, lambda: theta.clamp_(0, 1), 50, 0.05, best_per_row=True,
                   before_step=lambda step: "budget" if step == 4 else None, kind="real")
    assert out.stopped == "budget" and len(out.history) == 4 and out.steps_run == 4
    assert all(math.isfinite(v) for v in out.best_rows)


def test_a_checkpointed_batched_run_resumes_to_the_uninterrupted_result(tmp_path):
    whole_theta, losses = _problem([[0.6], [0.3]])
    whole = run_adam("whole", [whole_theta], losses, lambda: whole_theta.clamp_(0, 1), 12, 0.05, best_per_row=True,
                     kind="real")
    ckpt = tmp_path / "adam.safetensors"
    theta, losses = _problem([[0.6], [0.3]])
    first = run_adam("part", [theta], losses, lambda: theta.clamp_(0, 1), 12, 0.05, best_per_row=True,
                     checkpoint=FileStore(ckpt, 1), keep_best=False, before_step=lambda s: "cut" if s == 6 else None,
                     kind="real")
    assert first.stopped == "cut" and ckpt.exists()
    theta, losses = _problem([[0.6], [0.3]])         # a fresh process: the leaves as they started
    again = run_adam("part", [theta], losses, lambda: theta.clamp_(0, 1), 12, 0.05, best_per_row=True, checkpoint=FileStore(ckpt),
                     kind="real")
    assert again.best_rows == whole.best_rows and torch.equal(theta, whole_theta)
    assert [h.loss for h in again.history] == [h.loss for h in whole.history]


def test_a_ctrl_c_between_the_update_and_the_projection_resumes_without_applying_the_step_twice(tmp_path):
    """SIGINT inside `project` (after Adam's update): the update runs whole, the checkpoint says so."""
    import os
    import signal

    def quadratic():
        x = torch.tensor([0.9, 0.1], requires_grad=True)
        return x, (lambda: {"total": ((x - torch.tensor([0.3, 0.6])) ** 2).sum()})

    whole, loss = quadratic()
    run_adam("s", [whole], loss, lambda: whole.clamp_(0, 1), steps=8, lr=0.05, keep_best=False, kind="real")
    ckpt, calls = tmp_path / "c.safetensors", {"n": 0}
    cut, loss_cut = quadratic()

    def project():
        calls["n"] += 1
        if calls["n"] == 3:
            os.kill(os.getpid(), signal.SIGINT)
        cut.clamp_(0, 1)

    with pytest.raises(KeyboardInterrupt):
        run_adam("s", [cut], loss_cut, project, steps=8, lr=0.05, checkpoint=FileStore(ckpt, 100),
                 keep_best=False, kind="real")
    resumed, loss_resumed = quadratic()
    out = run_adam("s", [resumed], loss_resumed, lambda: resumed.clamp_(0, 1), steps=8, lr=0.05,
                   checkpoint=FileStore(ckpt, 100), keep_best=False, kind="real")
    assert [h.step for h in out.history] == list(range(9))
    assert torch.equal(resumed, whole)


def test_a_ctrl_c_held_back_over_an_update_reaches_the_handler_that_was_in_place():
    """A host's own SIGINT handler gets the signal too, after the block, once; outside a block at once."""
    import os
    import signal

    from diffproxy.search.interrupts import interrupts_deferred

    seen: list[str] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: seen.append("host"))
    try:
        with interrupts_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            seen.append("block ran on")
        assert seen == ["block ran on", "host"]
        with pytest.raises(ValueError):
            with interrupts_deferred():
                os.kill(os.getpid(), signal.SIGINT)
                raise ValueError("the block fails")
        assert seen == ["block ran on", "host", "host"]
    finally:
        signal.signal(signal.SIGINT, previous)
