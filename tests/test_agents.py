"""The agent seam: PPO through the same loop as DQN, checkpoints that record their agent, a user's
own agent class from its own package, and the one-line refusals."""

import contextlib
import copy
import json
import math
import signal
import textwrap

import pytest
import torch
from omegaconf import OmegaConf
from torchrl.data import Categorical

from failsafe_nav import load_config, make_env
from failsafe_nav.agents import DQNAgent, PPOAgent
from failsafe_nav.config import ConfigError
from failsafe_nav.training.checkpoint import (
    FORMAT_KEY,
    LEGACY_AGENT_KEYS,
    CheckpointError,
    check_agent,
    load_checkpoint,
    load_policy,
)
from failsafe_nav.training.trainer import Trainer, TrainingInterrupted
from tests.helpers import quiet_overrides


def tiny_run(tmp_path, every: int, *extra):
    """Overrides of a tiny run of 8 envs, validated and checkpointed every ``every`` frames."""
    return [
        "env.num_envs=8",
        "train.num_threads=1",
        "train.validation_episodes=8",
        f"train.validation_every_frames={every}",
        f"train.checkpoint_every_frames={every}",
        "train.progress_bar=false",
        "train.log_every_batches=1",
        "eval.episodes=8",
        "eval.trace_episodes=1",
        "recorder=none",
        f"hydra.run.dir={tmp_path}",
        *extra,
    ]


def ppo_overrides(tmp_path, *extra):
    """A tiny PPO run: 4 batches of 8 envs x 64 steps."""
    return tiny_run(
        tmp_path,
        1024,
        "agent=ppo",
        "train.total_frames=2048",
        "train.frames_per_batch=512",
        "agent.hidden_sizes=[32,32]",
        "agent.minibatch_size=128",
        "agent.epochs=2",
        *extra,
    )


def trained(tmp_path_factory, name: str, overrides):
    run_dir = tmp_path_factory.mktemp(name)
    trainer = Trainer(load_config(overrides(run_dir)), run_dir)
    return run_dir, trainer, trainer.train()


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    return trained(tmp_path_factory, "ppo", ppo_overrides)


@pytest.mark.slow  # a training
def test_ppo_trains_through_the_generic_loop_and_its_checkpoint_names_the_agent(ppo_run):
    run_dir, trainer, summary = ppo_run
    assert isinstance(trainer.agent, PPOAgent) and summary["train_frames"] == 2048
    assert trainer.updates == 4  # one learning step per batch
    state = load_checkpoint(run_dir)
    assert state["agent_class"] == "failsafe_nav.agents.PPOAgent"
    assert set(state["agent"]) == {"loss", "optimiser"}  # no replay buffer: on-policy
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["episodes"] == 8 and 0.0 <= metrics["success_rate"] <= 1.0
    losses = (run_dir / "logs" / "train" / "scalars" / "train" / "entropy.csv").read_text().splitlines()
    validation = run_dir / "logs" / "train" / "scalars" / "eval"
    assert len((validation / "false_goal_rate.csv").read_text().split()) == 2  # validated at 1024 and 2048 frames
    entropy = [float(line.split(",")[1]) for line in losses]
    assert len(entropy) == 4 and all(1.0 < h <= math.log(5) for h in entropy)  # nats over 5 actions, still exploring


@pytest.mark.slow  # a training
def test_a_ppo_checkpoint_loads_as_its_greedy_actor_with_the_trained_weights(ppo_run):
    run_dir, trainer, _ = ppo_run
    env = make_env(trainer.cfg, num_envs=4, seed=3)
    policy = load_policy(run_dir, env=env)
    td = env.reset()
    logits = policy(td.clone())["logits"]
    assert torch.equal(policy(td.clone())["action"], logits.argmax(-1))  # deterministic: the mode
    best = load_checkpoint(run_dir / "checkpoints" / "best.pt")
    for name, weight in policy.state_dict().items():
        assert torch.equal(weight, best["actor"][name]), name


def interrupted_and_resumed(cfg, run_dir, stop_at: int):
    """A run of ``cfg`` stopped by SIGTERM once ``stop_at`` frames are learnt from, then resumed
    from its checkpoint: (the resumed trainer, its summary)."""
    first = Trainer(cfg, run_dir)
    learn = first.agent.learn

    def learn_then_stop(data, frames):
        out = learn(data, frames)
        if frames == stop_at and not first.stop_requested:
            first.request_stop(signal.SIGTERM)
        return out

    first.agent.learn = learn_then_stop
    with pytest.raises(TrainingInterrupted, match=f"SIGTERM at {stop_at} frames"):
        first.train()
    resumed = Trainer(cfg, run_dir, resume=load_checkpoint(run_dir))
    return resumed, resumed.train()


def assert_same_run(resumed, summary, straight, straight_summary):
    for name, weight in straight.agent.loss.state_dict().items():
        assert torch.equal(resumed.agent.loss.state_dict()[name], weight), name
    for key in ("success_rate", "mean_return", "selected_frames", "train_episodes"):
        assert summary[key] == straight_summary[key], key


@pytest.mark.slow
def test_ppo_resumes_bit_exact_after_sigterm(tmp_path, ppo_run):
    _, straight, straight_summary = ppo_run
    resumed, summary = interrupted_and_resumed(
        load_config(ppo_overrides(tmp_path)), tmp_path, 1536
    )  # between checkpoints
    assert_same_run(resumed, summary, straight, straight_summary)


@pytest.mark.slow  # a training
def test_a_checkpoint_of_one_agent_is_refused_for_another_naming_both(ppo_run):
    run_dir, _, _ = ppo_run
    state = load_checkpoint(run_dir)
    with pytest.raises(CheckpointError, match=r"holds a ppo agent \(failsafe_nav.agents.PPOAgent\), not the agent=dqn"):
        check_agent(state, load_config([]).agent, f"checkpoint={run_dir}")
    check_agent(state, load_config(["agent=ppo"]).agent, "same agent")


def test_a_checkpoint_written_before_agents_were_selectable_loads_as_dqn(tmp_path):
    run_dir = tmp_path / "run"
    cfg = load_config(quiet_overrides(run_dir, "recorder=none", "train.total_frames=768"))
    Trainer(cfg, run_dir).train()
    state = load_checkpoint(run_dir / "checkpoints" / "best.pt")
    old_config = state["config"]  # back to format 2: no agent class, DQN's keys under train
    del old_config["agent"]["_target_"]
    for key in LEGACY_AGENT_KEYS:
        old_config["train"][key] = old_config["agent"].pop(key)
    legacy = {FORMAT_KEY: 2, "config": old_config, "actor": state["actor"], "frames": state["frames"]}
    torch.save(legacy, tmp_path / "old.pt")
    policy = load_policy(tmp_path / "old.pt", env=make_env(cfg, num_envs=2))
    for name, weight in policy.state_dict().items():
        assert torch.equal(weight, state["actor"][name]), name
    assert type(policy).__name__ == "QValueActor"


def test_renamed_dqn_keys_name_their_new_place():
    with pytest.raises(ConfigError, match="train.updates_per_batch was renamed agent.updates_per_batch"):
        load_config(["train.updates_per_batch=4"])


def test_bad_agent_configs_fail_in_one_line_naming_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"agent.minibatch_size=8192 is larger than train.frames_per_batch=4096"):
        load_config(["agent=ppo", "agent.minibatch_size=8192"])
    (tmp_path / "agent").mkdir()
    (tmp_path / "agent" / "untargeted.yaml").write_text("name: untargeted\nlr: 0.1\n")
    with pytest.raises(ConfigError, match=r"agent._target_ is missing \(agent=untargeted\)") as err:
        load_config(["agent=untargeted"], config_dirs=[tmp_path])
    assert "\n" not in str(err.value)
    (tmp_path / "localiser").mkdir()  # every group the same way: an option that names no class
    (tmp_path / "localiser" / "untargeted.yaml").write_text("name: untargeted\n")
    with pytest.raises(ConfigError, match=r"^localiser._target_ is missing \(localiser=untargeted\): name the"):
        load_config(["localiser=untargeted"], config_dirs=[tmp_path])
    (tmp_path / "agent" / "not_an_agent.yaml").write_text("_target_: collections.OrderedDict\nname: odd\n")
    cfg = load_config(["agent=not_an_agent"], config_dirs=[tmp_path])
    with pytest.raises(ConfigError, match=r"agent._target_='collections.OrderedDict' is not a subclass of .*Agent"):
        Trainer(cfg, tmp_path / "run")


def test_an_agent_that_does_not_fit_the_env_chain_is_refused(tmp_path):
    from failsafe_nav.agents.base import check_fits

    cfg = load_config(["env.angular_velocities=[-1.0,0.0,1.0]"])
    agent = DQNAgent(cfg.agent, 74, Categorical(5), "cpu")
    with pytest.raises(ConfigError, match=r"agent=dqn acts on observations of size 74 with 5 actions; .* has 74 and 3"):
        check_fits(agent, make_env(cfg, num_envs=1))


USER_AGENT = '''
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import QValueModule

from failsafe_nav.agents import Agent


class ImitateHeading(Agent):
    """Learns, by regression, to turn towards the goal: a user's agent in its own package."""

    def __init__(self, config, observation_size, action_spec, device):
        super().__init__(config, observation_size, action_spec, device)
        self.actor = self.policy = self.make_actor(config, observation_size, action_spec, device)
        self.optimiser = torch.optim.SGD(self.actor.parameters(), lr=config.lr)

    @classmethod
    def make_actor(cls, config, observation_size, action_spec, device):
        values = TensorDictModule(torch.nn.Linear(observation_size, action_spec.n), ["observation"], ["action_value"])
        return TensorDictSequential(values, QValueModule(spec=action_spec))

    def learn(self, batch, frames):
        heading = batch["observation"][..., -1:].reshape(-1, 1)  # goal bearing / pi, in [-1, 1]
        turns = torch.linspace(1, -1, self.action_spec.n)  # the five turns, right to left, as bearings
        target = -(heading - turns).abs()
        values = self.actor[0](batch.reshape(-1).select("observation"))["action_value"]
        loss = torch.nn.functional.mse_loss(values, target)
        self.optimiser.zero_grad()
        loss.backward()
        self.optimiser.step()
        return {"loss": loss.detach()}

    def state_dict(self, finished=False):
        return {"optimiser": self.optimiser.state_dict()}

    def load_state_dict(self, state):
        self.optimiser.load_state_dict(state["optimiser"])
'''


@pytest.mark.slow  # a training
def test_a_users_own_agent_from_its_own_package_trains_evaluates_and_resumes(tmp_path, monkeypatch):
    package = tmp_path / "my_agents"
    package.mkdir()
    (package / "__init__.py").write_text(textwrap.dedent(USER_AGENT))
    (tmp_path / "conf" / "agent").mkdir(parents=True)
    option = "_target_: my_agents.ImitateHeading\nname: imitate\nlr: 0.05\n"
    (tmp_path / "conf" / "agent" / "imitate.yaml").write_text(option)
    monkeypatch.syspath_prepend(str(tmp_path))
    run_dir = tmp_path / "run"
    overrides = [o for o in quiet_overrides(run_dir, "recorder=none") if not o.startswith("agent.")]
    cfg = load_config(["agent=imitate", *overrides], config_dirs=[tmp_path / "conf"])
    trainer = Trainer(cfg, run_dir)
    summary = trainer.train()
    assert summary["train_frames"] == 2048 and trainer.updates == 8
    loss = [float(line.split(",")[1]) for line in (run_dir / "logs/train/scalars/train/loss.csv").read_text().split()]
    assert loss[-1] < loss[0]  # it learns
    state = load_checkpoint(run_dir)
    assert state["agent_class"] == "my_agents.ImitateHeading" and "optimiser" in state["agent"]
    policy = load_policy(run_dir, env=make_env(cfg, num_envs=2))
    assert type(policy).__name__ == "TensorDictSequential"
    assert OmegaConf.select(cfg, "agent.lr") == 0.05


def drqn_overrides(tmp_path, *extra):
    """A tiny DRQN run: 6 batches of 8 envs x 32 steps, two 16-step sequences per env and batch."""
    return tiny_run(
        tmp_path,
        768,
        "agent=drqn",
        "train.total_frames=1536",
        "train.frames_per_batch=256",
        "agent.hidden_size=16",
        "agent.batch_size=4",
        "agent.buffer_size=2048",
        "agent.init_random_frames=512",
        "agent.updates_per_batch=2",
        *extra,
    )


@pytest.fixture(scope="module")
def drqn_run(tmp_path_factory):
    return trained(tmp_path_factory, "drqn", drqn_overrides)


@pytest.mark.slow  # a training
def test_drqn_stores_sequences_whose_hidden_state_is_carried_and_reset_per_episode(drqn_run):
    run_dir, trainer, summary = drqn_run
    assert [type(t).__name__ for t in trainer.env.transform][-2:] == ["InitTracker", "TensorDictPrimer"]
    assert summary["train_frames"] == 1536 and len(trainer.agent.buffer) == 1536 // 16
    stored = trainer.agent.buffer.storage[: len(trainer.agent.buffer)]
    assert stored.shape == (96, 16)
    h, next_h, start = stored["recurrent_state_h"], stored["next", "recurrent_state_h"], stored["is_init"].squeeze(-1)
    assert bool((h[start] == 0).all())  # a new episode starts from the zero state
    carried = ~start[:, 1:]
    assert torch.equal(h[:, 1:][carried], next_h[:, :-1][carried])  # and carries it otherwise
    assert float(h[~start].abs().sum()) > 0
    next_start = stored["next", "is_init"].squeeze(-1)  # the target's unroll restarts with the next episode
    assert torch.equal(next_start[:, :-1], start[:, 1:]) and not next_start[:, -1].any() and start[:, 1:].any()
    assert load_checkpoint(run_dir)["agent_class"] == "failsafe_nav.agents.DRQNAgent"


@pytest.mark.slow  # a training
def test_a_drqn_checkpoint_evaluates_with_its_recurrent_state_in_the_chain(drqn_run):
    run_dir, trainer, _ = drqn_run
    env = make_env(trainer.cfg, num_envs=3, seed=4)
    policy = load_policy(run_dir, env=env)
    td = env.rollout(6, policy, break_when_any_done=False)
    assert td["next", "recurrent_state_h"].shape == (3, 6, 1, 16)
    assert not torch.equal(td["next", "recurrent_state_h"][:, 0], td["next", "recurrent_state_h"][:, 5])
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["episodes"] == 8


@pytest.mark.slow
def test_drqn_resumes_bit_exact_after_sigterm(tmp_path, drqn_run):
    _, straight, straight_summary = drqn_run
    resumed, summary = interrupted_and_resumed(load_config(drqn_overrides(tmp_path)), tmp_path, 1024)
    assert_same_run(resumed, summary, straight, straight_summary)
    size = len(straight.agent.buffer)
    assert torch.equal(
        resumed.agent.buffer.storage[:size]["observation"], straight.agent.buffer.storage[:size]["observation"]
    )


def test_drqn_sequences_must_fit_the_episodes_and_the_batches():
    with pytest.raises(ConfigError, match=r"agent.sequence_length=300 is longer than env.max_steps=200"):
        load_config(["agent=drqn", "agent.sequence_length=300", "train.frames_per_batch=9600"])
    with pytest.raises(ConfigError, match=r"agent.sequence_length=12 does not divide the 32 steps per env"):
        load_config(["agent=drqn", "agent.sequence_length=12"])


@pytest.mark.slow
def test_the_evaluate_command_rebuilds_the_agent_of_a_checkpoint_and_refuses_another(ppo_run, tmp_path):
    from tests.helpers import run_cli, run_main

    run_dir, _, _ = ppo_run
    common = [f"checkpoint={run_dir}", "eval.episodes=4", "recorder=none", "device=cpu"]
    done = run_cli("failsafe_nav.evaluate", *common, f"hydra.run.dir={tmp_path / 'eval'}")
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "eval" / "metrics.json").read_text())["config"]["agent"]["name"] == "ppo"
    refused = run_main("failsafe_nav.evaluate", *common, "agent=dqn", f"hydra.run.dir={tmp_path / 'other'}")
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines()[-1].startswith("checkpoint error: checkpoint=")
    assert "holds a ppo agent (failsafe_nav.agents.PPOAgent), not the agent=dqn" in refused.stderr


def replay_sample(size: int, observation_size: int, n_steps: bool, seed: int = 0):
    """A replay sample as the buffer holds it: index actions, some terminal transitions."""
    from tensordict import TensorDict

    gen = torch.Generator().manual_seed(seed)
    done = torch.rand(size, 1, generator=gen) < 0.2
    sample = TensorDict(
        {
            "observation": torch.randn(size, observation_size, generator=gen),
            "action": torch.randint(0, 5, (size,), generator=gen),
            "next": {
                "observation": torch.randn(size, observation_size, generator=gen),
                "reward": torch.randn(size, 1, generator=gen),
                "done": done,
                "terminated": done.clone(),
            },
        },
        [size],
    )
    if n_steps:
        sample.set("steps_to_next_obs", torch.randint(1, 4, (size,), generator=gen))
    return sample


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"double_dqn": False, "loss_function": "l2"},
        {"dueling": True, "n_steps": 1, "loss_function": "l1"},
        {"reduction": "none"},  # the per-transition loss a loss term weighs (ADVISOR)
    ],
)
def test_the_lean_td_loss_is_torchrls_dqn_loss_bit_for_bit(options):
    options = dict(options)
    reduction = options.pop("reduction", "mean")
    config = load_config(["agent.hidden_sizes=[64,64]", *(f"agent.{k}={v}" for k, v in options.items())]).agent
    agent = DQNAgent(config, 74, Categorical(5), "cpu")
    for _ in range(3):  # the target network apart from the online one
        agent.update(replay_sample(32, 74, config.n_steps > 1, seed=1), frames=0)
    agent.loss.reduction = reduction
    sample = replay_sample(32, 74, config.n_steps > 1)
    network = agent.actor.module[0].module

    def loss_and_grads(loss):
        agent.optimiser.zero_grad(set_to_none=True)
        (loss.mean() if reduction == "none" else loss).backward()
        return loss.detach(), [p.grad.clone() for p in network.parameters()]

    theirs, their_grads = loss_and_grads(agent.loss(sample.clone())["loss"])
    ours, our_grads = loss_and_grads(agent.rl_loss(sample) if reduction == "mean" else agent.td_loss(sample))
    assert ours.shape == theirs.shape == ((32,) if reduction == "none" else ())
    assert torch.equal(ours, theirs)
    assert all(torch.equal(a, b) for a, b in zip(our_grads, their_grads, strict=True))
    assert float(theirs.abs().sum()) > 0  # a batch that trains


def test_the_soft_target_update_is_torchrls_bit_for_bit():
    from torchrl.objectives import SoftUpdate

    from failsafe_nav.agents.dqn import ForeachSoftUpdate

    config = load_config(["agent.hidden_sizes=[64,64]"]).agent
    ours, theirs = DQNAgent(config, 74, Categorical(5), "cpu"), DQNAgent(config, 74, Categorical(5), "cpu")
    assert isinstance(ours.target_updater, ForeachSoftUpdate)
    theirs.loss.load_state_dict(ours.loss.state_dict())
    theirs.target_updater = SoftUpdate(theirs.loss, tau=config.tau)
    for seed in range(6):  # online and target networks apart, then tracked
        if seed == 3:  # a resume loads the parameters in place: the updater still tracks them
            ours.loss.load_state_dict(theirs.loss.state_dict())
        for agent in (ours, theirs):
            agent.update(replay_sample(32, 74, False, seed=seed), frames=0)
    target = ours.loss.target_value_network_params
    assert all(
        torch.equal(a, b)
        for a, b in zip(
            target.values(True, True), theirs.loss.target_value_network_params.values(True, True), strict=True
        )
    )
    sample = replay_sample(32, 74, False, seed=9)  # the bound target network saw the load as well
    assert torch.equal(ours.rl_loss(sample), ours.loss(sample.clone())["loss"])
    online = ours.loss.value_network_params
    assert max((a - b).abs().max() for a, b in zip(target.values(True, True), online.values(True, True))) > 1e-6


def test_the_agents_adam_kernels_are_torchs_adam_bit_for_bit_and_fused_rounds_otherwise():
    """foreach is torch's default (per-parameter) CPU Adam bit for bit, fused is torch's fused Adam;
    the two kernels part by rounding only (about 1e-8 after 20 steps)."""
    from failsafe_nav.agents.base import adam

    torch.manual_seed(0)
    start = torch.nn.Sequential(torch.nn.Linear(74, 64), torch.nn.ReLU(), torch.nn.Linear(64, 5))
    nets = {name: copy.deepcopy(start) for name in ("foreach", "default", "fused", "torch_fused")}
    steps = {
        "foreach": adam(nets["foreach"].parameters(), 1e-3, "foreach"),
        "default": torch.optim.Adam(nets["default"].parameters(), lr=1e-3),
        "fused": adam(nets["fused"].parameters(), 1e-3, "fused"),
        "torch_fused": torch.optim.Adam(nets["torch_fused"].parameters(), lr=1e-3, fused=True),
    }
    for step in range(20):
        for name, net in nets.items():
            net.zero_grad()
            net(torch.randn(32, 74, generator=torch.Generator().manual_seed(step))).square().mean().backward()
            steps[name].step()

    def largest_difference(a, b):
        pairs = zip(nets[a].parameters(), nets[b].parameters(), strict=True)
        return max(float((x - y).detach().abs().max()) for x, y in pairs)

    assert largest_difference("foreach", "default") == 0.0
    assert largest_difference("fused", "torch_fused") == 0.0
    assert 0.0 < largest_difference("foreach", "fused") < 1e-6
    assert (nets["foreach"][0].weight - start[0].weight).abs().max() > 1e-3  # 20 steps moved them
    with pytest.raises(ValueError, match="Adam kernel 'sgd': one of fused, foreach"):
        adam(start.parameters(), 1e-3, "sgd")


def test_a_batchs_replay_samples_drawn_at_once_are_the_samples_of_one_draw_each():
    """DQNAgent.samples(count): count draws of batch_size from the buffer, bit for bit and with the
    generator left where count draws leave it, the rewards scaled by reward_scale."""
    config = load_config(["agent.hidden_sizes=[16,16]", "agent.batch_size=32", "agent.reward_scale=0.5"]).agent
    agent = DQNAgent(config, 74, Categorical(5), "cpu")
    agent.buffer.extend(replay_sample(1000, 74, True))
    torch.manual_seed(7)
    one_by_one = [agent.buffer.sample(32) for _ in range(6)]
    after = torch.rand(3)
    torch.manual_seed(7)
    at_once = agent.samples(6)
    assert torch.equal(torch.rand(3), after)
    assert [len(s) for s in at_once] == [32] * 6
    for ours, theirs in zip(at_once, one_by_one, strict=True):
        assert torch.equal(ours.get(("next", "reward")), theirs.get(("next", "reward")) * 0.5)
        for key in ("observation", ("next", "observation"), "action", ("next", "terminated"), "steps_to_next_obs"):
            assert torch.equal(ours.get(key), theirs.get(key)), key
    assert not torch.equal(at_once[0].get("observation"), at_once[1].get("observation"))
    assert agent.samples(0) == []


def test_the_epsilon_decay_is_torchrls_bit_for_bit_in_any_chunks():
    from torchrl.modules import EGreedyModule

    from failsafe_nav.agents.dqn import EpsilonGreedy

    ours, theirs = (
        cls(Categorical(5), eps_init=1.0, eps_end=0.05, annealing_num_steps=1000)
        for cls in (EpsilonGreedy, EGreedyModule)
    )
    for frames in (1, 7, 256, 300, 1024, 13, 2048):  # past the end of the annealing
        ours.step(frames)
        theirs.step(frames)
        assert ours.eps.dtype == theirs.eps.dtype == torch.float32
        assert torch.equal(ours.eps, theirs.eps), frames
    assert float(ours.eps) == pytest.approx(0.05)
    resumed = EpsilonGreedy(Categorical(5), eps_init=1.0, eps_end=0.05, annealing_num_steps=1000)
    resumed.load_state_dict(theirs.state_dict())  # a checkpoint of either loads in the other
    assert torch.equal(resumed.eps, theirs.eps)


@pytest.mark.parametrize("scale", [1e-3, 1e3, float("nan")])
def test_the_gradient_clip_is_torchs_to_the_bit_whether_it_multiplies_or_not(scale):
    """``clip_grad_norm`` skips torch's multiplication by exactly 1 on the CPU: the norm and the
    gradients equal ``torch.nn.utils.clip_grad_norm_``'s bit for bit below the clip (skipped),
    above it (clipped) and with a NaN gradient (multiplied, as torch does), and on the whole-batch
    path a GPU takes."""
    from failsafe_nav.agents.base import clip_grad_norm
    from failsafe_nav.devices import whole_batch_paths

    def gradients():
        torch.manual_seed(0)
        layers = torch.nn.Sequential(torch.nn.Linear(7, 16), torch.nn.ReLU(), torch.nn.Linear(16, 3))
        (layers(torch.randn(5, 7)).sum() * scale).backward()
        return list(layers.parameters())

    expected = gradients()
    expected_norm = torch.nn.utils.clip_grad_norm_(expected, 10.0)
    for path in (contextlib.nullcontext(), whole_batch_paths()):
        got = gradients()
        with path:
            norm = clip_grad_norm(iter(got), 10.0)  # a generator, as an agent's parameters() gives
        assert torch.equal(norm, expected_norm) or (norm.isnan() and expected_norm.isnan())
        for p, q in zip(got, expected):
            assert torch.equal(p.grad.view(torch.int32), q.grad.view(torch.int32))
    clipped = float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(p.grad) for p in expected])))
    assert (clipped < 10.0) if scale < 1 else (abs(clipped - 10.0) < 1e-3 if scale > 1 else math.isnan(clipped))
