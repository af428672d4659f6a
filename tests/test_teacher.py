"""The privileged teacher (training/teacher.py): its schedules, the DAgger mixture, the agents'
imitation terms, bad input, and trainings that imitate, keep the student alone and resume exactly."""

import pytest
import torch
from tensordict import TensorDict

from failsafe_nav import load_config, load_policy
from failsafe_nav.agents.planner import CoastalPlanner
from failsafe_nav.arguments import ConfigError
from failsafe_nav.pipeline import make_env
from failsafe_nav.training.checkpoint import BEST, load_checkpoint
from failsafe_nav.training.teacher import (
    TEACHER_ACTION,
    TEACHER_DROVE,
    Advisor,
    Teacher,
    TeacherMixture,
    large_margin_loss,
    linear_schedule,
)
from failsafe_nav.training.trainer import Trainer
from tests.helpers import quiet_overrides, read_logs, run_main


def test_schedules_fall_linearly_then_hold():
    assert [linear_schedule(1.0, 0.0, f, 100) for f in (0, 25, 100, 400)] == [1.0, 0.75, 0.0, 0.0]
    teacher = Teacher(CoastalPlanner(), beta_init=0.9, beta_end=0.1, beta_anneal_frames=1000, weight_init=2.0)
    assert teacher.beta(500) == pytest.approx(0.5) and teacher.beta(10**6) == pytest.approx(0.1)
    assert teacher.weight(150000) == pytest.approx(1.0) and teacher.weight(300000) == 0.0


def test_large_margin_loss_is_zero_once_the_teachers_action_leads_by_the_margin():
    values = torch.tensor([[1.0, 2.0, 0.0], [3.0, 2.0, 0.5]])
    # row 0: the teacher says 0, action 1 leads: max(1, 2.8, 0.8) - 1 = 1.8; row 1: 0 leads by 1 > 0.8: 0
    assert float(large_margin_loss(values, torch.tensor([0, 0]), 0.8)) == pytest.approx(0.9)
    assert float(large_margin_loss(values, torch.tensor([1, 0]), 0.8)) == pytest.approx(0.0)


def test_advisors_weight_is_high_where_the_observation_tells_the_teachers_action_and_low_where_it_cannot():
    # half the states: the label is the observation's argmax (imitable); the other half, marked in the
    # observation, a draw the observation does not show (the imitation gap: the teacher reads what the
    # student cannot see); a fresh batch each step, as sampled from a replay buffer
    torch.manual_seed(0)

    def states():
        observation = torch.randn(256, 6)
        gap = torch.arange(256) >= 128
        observation[:, 5] = 3.0 * gap
        return observation, torch.where(gap, torch.randint(0, 5, (256,)), observation[:, :5].argmax(-1)), gap

    advisor = Advisor(6, 5, [64, 64], alpha=4.0, lr=0.003, device="cpu")
    first, _ = advisor.weights(*states()[:2])
    for _ in range(400):
        observation, label, gap = states()
        weight, cross_entropy = advisor.weights(observation, label)
    # measured: 0.002 everywhere at first (p = 0.2 ** 4); after 400 steps 0.87 where the observation
    # tells the label, 0.0016 in the gap (p stays 1/5, as it should)
    assert float(first.max()) < 0.01
    assert float(weight[~gap].mean()) > 0.75 and float(weight[gap].mean()) < 0.01
    assert weight.shape == label.shape and not weight.requires_grad and float(cross_entropy) > 0.5


def test_with_advisor_dqn_mixes_td_and_margin_per_transition_as_one_minus_lambda_and_lambda(tmp_path):
    cfg = load_config(quiet_overrides(tmp_path, *TINY, "teacher.weighting=advisor"))
    trainer = Trainer(cfg, tmp_path)
    agent = trainer.agent
    batch = trainer.env.rollout(4, break_when_any_done=False).reshape(-1)[:32]
    batch.set("teacher_action", torch.randint(0, 5, (32,)))
    batch.set(("next", "steps_to_next_obs"), torch.ones(32, 1, dtype=torch.long))
    batch.set("steps_to_next_obs", torch.ones(32, 1, dtype=torch.long))
    values = agent.actor(batch.select("observation").clone()).get("action_value")
    label = batch.get("teacher_action")[:, None]
    others = torch.arange(values.shape[-1]) != label  # DQfD: max_a [Q(a) + 0.8 (a != a_E)] - Q(a_E)
    margins = (values + 0.8 * others).amax(-1) - values.gather(-1, label).squeeze(-1)
    td = agent.td_loss(batch.clone())  # per transition
    assert td.shape == (32,)
    advice = torch.rand(32)
    trainer.imitation.advisor.weights = lambda observation, label: (advice, torch.tensor(0.0))
    trainer.teacher.weight = lambda frames: 0.5
    lam = 0.5 * advice
    expected = ((1 - lam) * td).mean() + (lam * margins).mean()
    agent.optimiser.step = lambda: None  # the loss of this step, weights unchanged
    out = agent.update(batch.clone(), frames=0)
    assert float(out["loss"]) == pytest.approx(float(expected), rel=1e-5)
    assert float(out["advisor_weight"]) == pytest.approx(float(advice.mean()))
    trainer.teacher.advisor_keeps_rl = True  # the RL loss at full weight, ADVISOR's scaling the margin alone
    out = agent.update(batch.clone(), frames=0)
    assert float(out["loss"]) == pytest.approx(float(td.mean() + (lam * margins).mean()), rel=1e-5)


class Constant(torch.nn.Module):
    """A student that always turns hardest left (action 0)."""

    in_keys, out_keys = ["observation"], ["action"]

    def forward(self, tensordict):
        return tensordict.set("action", torch.zeros(tensordict.shape, dtype=torch.long))


@pytest.mark.slow  # 512 envs under the planner for many steps
def test_the_mixture_takes_the_teachers_action_with_probability_beta_and_labels_every_step():
    cfg = load_config(["env.num_envs=512", "train.frames_per_batch=512", "map=scatter"])
    env = make_env(cfg, seed=3, device="cpu")
    planner = CoastalPlanner()
    planner.bind(env)
    state = env.reset()
    labels = planner(state.clone()).get("action")
    assert (labels != 0).float().mean() > 0.5  # the planner seldom wants the student's hard left
    torch.manual_seed(0)
    for beta in (0.0, 0.3, 1.0):
        out = TeacherMixture(Constant(), Teacher(planner), beta)(state.clone())
        assert torch.equal(out.get(TEACHER_ACTION), labels)
        drove = out.get(TEACHER_DROVE)
        assert torch.equal(out.get("action"), torch.where(drove, labels, 0))
        assert float(drove.float().mean()) == pytest.approx(beta, abs=0.06)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            ["teacher.policy._target_=failsafe_nav.agents.DQNAgent"],
            "teacher.policy._target_='failsafe_nav.agents.DQNAgent' is not a privileged policy",
        ),
        (["agent=coastal_planner"], "with agent=coastal_planner: an oracle planner learns nothing"),
        (["teacher.beta_init=1.5"], r"teacher.beta_init=1.5 is not allowed: expected a number in \[0, 1\]"),
        (["teacher.weight_end=-1"], "teacher.weight_end=-1.0 is not allowed: expected a number >= 0"),
        (["teacher.reinforcement=false", "teacher.weight_init=0"], "the student would learn nothing"),
        (["teacher.beta_anneal_frames=0"], "teacher.beta_anneal_frames=0 is not allowed"),
        (["teacher.weighting=mean"], "teacher.weighting='mean' is not allowed: expected one of schedule, advisor"),
        (["teacher.weighting=advisor", "teacher.reinforcement=false"], "ADVISOR hands the states the student"),
        (["teacher.weighting=advisor", "teacher.weight_init=1.5"], "both weights must lie in"),
        (["teacher.advisor_alpha=0"], "teacher.advisor_alpha=0.0 is not allowed: expected a number > 0"),
    ],
)
def test_a_teacher_the_run_cannot_use_is_refused_in_one_line(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_config(["teacher=coastal_planner", "teacher.weight_end=0", *overrides])


def test_a_users_agent_without_an_imitation_term_is_refused_a_teacher(tmp_path, monkeypatch):
    (tmp_path / "my_agent.py").write_text("from failsafe_nav.agents import Agent\n\n\nclass Mine(Agent):\n    pass\n")
    (tmp_path / "conf" / "agent").mkdir(parents=True)
    (tmp_path / "conf" / "agent" / "mine.yaml").write_text("_target_: my_agent.Mine\nname: mine\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    load_config(["agent=mine"], config_dirs=[tmp_path / "conf"])  # fine without a teacher
    with pytest.raises(ConfigError, match="agent=mine has no imitation term: a teacher needs an agent whose"):
        load_config(["agent=mine", "teacher=coastal_planner"], config_dirs=[tmp_path / "conf"])


def test_the_teacher_options_compose_with_their_planners():
    for name, planner in (("coastal_planner", "CoastalPlanner"), ("belief_planner", "BeliefSpacePlanner")):
        cfg = load_config([f"teacher={name}", "localiser=ekf_slam"])
        assert cfg.teacher.policy._target_.endswith(planner) and cfg.teacher.policy.dt == cfg.env.dt
    assert load_config([]).teacher is None
    advisor = load_config(["teacher=coastal_planner_advisor"]).teacher
    assert advisor.weighting == "advisor" and advisor.policy._target_.endswith("CoastalPlanner")


TINY = ["recorder=none", "train.log_every_batches=1", "teacher=coastal_planner"]
PPO = ["agent=ppo", "agent.minibatch_size=128", "agent.epochs=2", "agent.hidden_sizes=[32,32]"]


def ppo_overrides(tmp_path, *extra):
    dqn_only = ("agent.init_random", "agent.buffer", "agent.batch_size", "agent.hidden", "agent.updates_per_batch")
    return [o for o in quiet_overrides(tmp_path, *extra) if not o.startswith(dqn_only)] + PPO


@pytest.mark.slow
def test_dqn_with_a_teacher_keeps_its_labels_and_saves_the_student_alone(tmp_path):
    trainer = Trainer(load_config(quiet_overrides(tmp_path, *TINY)), tmp_path)
    trainer.train()
    stored = trainer.agent.buffer[:]
    assert TEACHER_ACTION in stored.keys() and len(stored) == 2048  # every visited state, labelled
    assert trainer.agent.actor.in_keys == ["observation"]  # no truth key reaches the student
    best = torch.load(tmp_path / "checkpoints" / BEST, weights_only=False)
    assert set(best["actor"]) == set(trainer.agent.actor.state_dict())
    policy = load_policy(tmp_path)
    out = policy(TensorDict({"observation": torch.zeros(4, trainer.agent.observation_size)}, [4]))
    assert out.get("action").shape == (4,)  # the observation alone drives it


@pytest.mark.slow
@pytest.mark.parametrize("agent, floor", [("dqn", 0.35), ("ppo", 0.35), ("drqn", 0.25)])
def test_dagger_alone_teaches_the_student_the_planners_actions(tmp_path, agent, floor):
    from tests.test_agents import drqn_overrides

    extra = [*TINY, "teacher.reinforcement=false", "teacher.weight_end=1", "train.total_frames=6144"]
    overrides = {
        "dqn": lambda: quiet_overrides(tmp_path, *extra, "agent.lr=0.001"),
        "ppo": lambda: ppo_overrides(tmp_path, *extra),
        "drqn": lambda: drqn_overrides(tmp_path, *extra, "agent.lr=0.001"),
    }[agent]()
    trainer = Trainer(load_config(overrides), tmp_path)
    trainer.train()
    lines = (tmp_path / "logs/train/scalars/train/teacher_agreement.csv").read_text().split()
    agreement = [float(line.split(",")[1]) for line in lines]
    # measured (2026-12-21): 0.11-0.14 at first, 0.45 / 0.41 / 0.32 over the last four batches of 24
    # (dqn / ppo / drqn); the planner reads the true map, so even cloning on many episodes agrees on
    # only about half the steps (issue 26), and these are 6k-frame runs of tiny networks
    assert agreement[0] < 0.2 and sum(agreement[-4:]) / 4 > floor, agreement


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["dqn", "ppo_asymmetric", "dqn_advisor", "ppo_advisor"])
def test_a_teaching_run_interrupted_and_resumed_equals_an_uninterrupted_one(tmp_path, agent):
    from tests.test_resume import stop_at

    run = [*TINY, "train.total_frames=1536", "train.checkpoint_every_frames=512", "train.validation_every_frames=768"]

    def overrides_of(run_dir):
        advisor = ["teacher.weighting=advisor"] if agent.endswith("advisor") else []
        if agent.startswith("dqn"):
            return quiet_overrides(run_dir, *run, *advisor)
        # the teacher's labels in the on-policy batch, and a privileged critic in latest.pt
        return ppo_overrides(run_dir, *run, *(advisor or ["agent.asymmetric_critic=true"]))

    straight_dir, resumed_dir = tmp_path / "straight", tmp_path / "resumed"
    straight = Trainer(load_config(overrides_of(straight_dir)), straight_dir)
    expected = straight.train()
    first = Trainer(load_config(overrides_of(resumed_dir)), resumed_dir)
    stop_at(first, 768)
    with pytest.raises(Exception, match="SIGTERM at 768 frames"):
        first.train()
    state = load_checkpoint(resumed_dir)
    if agent.endswith("advisor"):  # ADVISOR's auxiliary actor, mid-training
        assert set(state["teacher"]["advisor"]) == {"network", "optimiser"}
    elif agent == "dqn":  # the aggregated labels
        assert TEACHER_ACTION in state["agent"]["replay"]["data"]["transitions"]
    else:
        assert any(key.startswith("critic_network_params") for key in state["agent"]["loss"])
    resumed = Trainer(load_config(overrides_of(resumed_dir)), resumed_dir, resume=state)
    summary = resumed.train()
    clock = ("train_seconds", "train_frames_per_s")
    assert {k: v for k, v in summary.items() if k not in clock} == {k: v for k, v in expected.items() if k not in clock}
    assert read_logs(resumed_dir) == read_logs(straight_dir)  # teacher_beta and agreement continued
    for a, b in zip(straight.agent.actor.state_dict().values(), resumed.agent.actor.state_dict().values()):
        assert torch.equal(a, b)


@pytest.mark.slow
def test_the_command_line_refuses_a_teacher_with_a_planner_agent_in_one_line(tmp_path):
    result = run_main(
        "failsafe_nav.train", "teacher=coastal_planner", "agent=coastal_planner", f"hydra.run.dir={tmp_path}/run"
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        "config error: teacher=coastal_planner with agent=coastal_planner: an oracle planner learns nothing, so "
        "there is nothing to teach (teacher=none, or a learning agent: agent=dqn, agent=ppo)"
    ]
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_the_advisor_tool_bins_the_auxiliary_actors_weight_by_clearance_and_refuses_other_runs(tmp_path):
    from failsafe_nav.tools.advisor_weights import advisor_weights_by_clearance

    advised, plain = tmp_path / "advised", tmp_path / "plain"
    Trainer(load_config(quiet_overrides(advised, *TINY, "teacher.weighting=advisor")), advised).train()
    rows = advisor_weights_by_clearance(advised, envs=8, steps=60)
    assert sum(row["share"] for row in rows) == pytest.approx(1.0)
    for row in rows:  # w = p ** alpha, so never above p; a 2k-frame auxiliary actor is still near 1/5
        assert 0.0 < row["w"] <= row["p"] < 0.6 and 0.0 <= row["agreement"] <= 1.0
    Trainer(load_config(quiet_overrides(plain, *TINY)), plain).train()
    with pytest.raises(ConfigError, match="was not trained with teacher.weighting=advisor"):
        advisor_weights_by_clearance(plain)


USER_STUDENT = '''
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import QValueModule

from failsafe_nav.agents import Agent
from failsafe_nav.agents.base import gradient_step
from failsafe_nav.capabilities import Capabilities


class HeadingStudent(Agent):
    """A user's agent in its own package: a linear Q-function whose own loss regresses the values
    towards the goal's bearing; it declares its Q-values and nothing of any teacher."""

    capabilities = Capabilities(trains=True, imitation_scores="action_value")

    def __init__(self, config, observation_size, action_spec, device):
        super().__init__(config, observation_size, action_spec, device)
        self.actor = self.policy = self.make_actor(config, observation_size, action_spec, device)
        self.optimiser = torch.optim.Adam(self.actor.parameters(), lr=config.lr)

    @classmethod
    def make_actor(cls, config, observation_size, action_spec, device):
        values = TensorDictModule(torch.nn.Linear(observation_size, action_spec.n), ["observation"], ["action_value"])
        return TensorDictSequential(values, QValueModule(spec=action_spec))

    def imitation_scores(self, batch):
        return self.actor[0](batch.select("observation"))["action_value"]

    def rl_loss(self, batch, weights=None, logs=None):
        heading = batch["observation"][..., -1:]
        each = (self.imitation_scores(batch) + (heading - torch.linspace(1, -1, 5)).abs()).pow(2).mean(-1)
        return each.mean() if weights is None else (weights * each).mean()

    def learn(self, batch, frames):
        logs = {}
        loss = self.step_loss(batch.reshape(-1), frames, logs)
        gradient_step(self.optimiser, loss)
        return {"loss": loss.detach(), **logs}
'''


@pytest.mark.slow  # a training
def test_a_users_agent_learns_from_a_teacher_without_imitation_code_of_its_own(tmp_path, monkeypatch):
    import textwrap

    package = tmp_path / "my_students"
    package.mkdir()
    (package / "__init__.py").write_text(textwrap.dedent(USER_STUDENT))
    (tmp_path / "conf" / "agent").mkdir(parents=True)
    (tmp_path / "conf" / "agent" / "student.yaml").write_text(
        "_target_: my_students.HeadingStudent\nname: student\nlr: 0.01\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    run_dir = tmp_path / "run"
    run = [o for o in quiet_overrides(run_dir, *TINY) if not o.startswith("agent.")]
    dagger = ["teacher.reinforcement=false", "teacher.weight_end=1", "train.total_frames=6144"]
    cfg = load_config(["agent=student", *run, *dagger], config_dirs=[tmp_path / "conf"])
    trainer = Trainer(cfg, run_dir)
    trainer.train()
    logs = run_dir / "logs/train/scalars/train"
    agreement = [float(line.split(",")[1]) for line in (logs / "teacher_agreement.csv").read_text().split()]
    imitation = [float(line.split(",")[1]) for line in (logs / "imitation_loss.csv").read_text().split()]
    assert imitation[-1] < imitation[0]  # the teacher's large-margin term, on the student's own Q-values
    # measured (2026-12-24): agreement 0.17 at first, 0.44 over the last four of 24 batches; the
    # large-margin term 1.13 -> 0.85
    assert sum(agreement[-4:]) / 4 > agreement[0] + 0.2, agreement
    assert trainer.agent.carried_keys == (TEACHER_ACTION,)  # what the term reads, kept by the agent
