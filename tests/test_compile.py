"""``compile=true``: torch.compile'd SAC losses agree with the eager ones, train, and resume exactly."""

import dataclasses
import os
import shutil

import pytest
import torch

from agents.common import load_checkpoint
from agents.trainer import FINAL_NAME
from multifinger.task import TaskConfig

IDS = [0, 10, 20]
# torch.compile's CPU code generation builds C++ (inductor looks for $CXX, then g++ or clang++)
needs_compiler = pytest.mark.skipif(not any(shutil.which(c) for c in (os.environ.get("CXX", "g++"), "g++", "clang++")),
                                    reason="torch.compile needs a C++ compiler")


def _random_batch(algo, n=64):
    gen = torch.Generator().manual_seed(0)
    fake = algo.env.fake_tensordict().select(*algo.transition_keys).expand(n).clone()
    return fake.apply(lambda x: torch.rand(x.shape, generator=gen) * 2 - 1 if x.is_floating_point() else x)


@needs_compiler
def test_compiled_sac_losses_agree_with_the_eager_ones():
    """The same networks, batch and random stream: the compiled losses equal the eager ones to float32 rounding;
    the module keeps the eager loss's state_dict keys (checkpoints do not depend on the setting)."""
    from agents.sac import SAC, SACConfig

    cfg = SACConfig(task=TaskConfig(planner="geometric"), progress=False)
    torch.manual_seed(0)
    eager = SAC(cfg)
    torch.manual_seed(0)
    compiled = SAC(dataclasses.replace(cfg, compile=True))
    assert compiled.loss_module._compiled_call_impl is not None and eager.loss_module._compiled_call_impl is None
    assert compiled.loss_module.state_dict().keys() == eager.loss_module.state_dict().keys()
    compiled.loss_module.load_state_dict(eager.loss_module.state_dict())
    batch = _random_batch(eager)
    outs = []
    for algo in (eager, compiled, compiled):  # the second compiled call runs the cached graph
        torch.manual_seed(1)
        outs.append(algo.loss_module(batch.clone()))
    for key in ("loss_qvalue", "loss_actor", "loss_alpha", "entropy"):
        e, c, c2 = (float(o[key].detach()) for o in outs)
        assert c == pytest.approx(e, rel=1e-5, abs=1e-6), key
        assert c2 == c, key
    eager.env.close()
    compiled.env.close()


def test_multi_agent_sac_refuses_compile():
    from agents.masac import MASACConfig

    with pytest.raises(ValueError, match="compile=true"):
        MASACConfig(compile=True)


@needs_compiler
@pytest.mark.slow
def test_a_compiled_run_resumes_exactly(tmp_path):
    """50 compiled steps, resumed to 100 in a fresh compilation, end where a straight 100-step run ends, bit for bit."""
    from agents.sac import SACConfig, train

    cfg = SACConfig(total_steps=50, learning_starts=10, batch_size=16, checkpoint_every=50, compile=True,
                    task=TaskConfig(planner="geometric"), progress=False)
    train(cfg, tmp_path / "resumed", object_ids=IDS)
    train(dataclasses.replace(cfg, total_steps=100), tmp_path / "resumed", resume=True, object_ids=IDS)
    train(dataclasses.replace(cfg, total_steps=100), tmp_path / "straight", object_ids=IDS)
    a, b = (load_checkpoint(tmp_path / d / FINAL_NAME)["loss"] for d in ("straight", "resumed"))
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
