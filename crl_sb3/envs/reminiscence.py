"""The ``ReminiscenceTherapy-v0`` Gymnasium environment."""

from __future__ import annotations

import os
from bisect import bisect_right
from collections.abc import Mapping
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crl_sb3._checks import is_finite_number, is_int
from crl_sb3.envs.patient import (
    NEW_TRIGGER,
    STOP,
    PatientModel,
    PatientParams,
    compile_params,
    make_patient,
    perturbed,
)
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule, next_streaks
from crl_sb3.envs.spaces import (
    ACTION_NAMES,
    GIVE_CHOICE,
    N_ACTIONS,
    N_ROBOT_ACTIONS,
    N_STATES,
    START_STATE,
    STATE_FACTORS,
    STATE_LABELS,
    validate_action,
)
from crl_sb3.envs.truth import GroundTruthGraph, ground_truth_graph

#: per state, ``(RP, E + 1, C)`` as plain ints (what the step and the render read)
_FACTORS = tuple(tuple(int(x) for x in row) for row in STATE_FACTORS)
_RELEVANCE_TEXT = ("no response", "irrelevant response", "relevant response")
_EMOTION_TEXT = ("negative", "neutral", "positive")
_RELEVANCE_RGB = ((170, 170, 170), (240, 200, 80), (80, 180, 90))
_EMOTION_RGB = ((210, 70, 60), (190, 190, 190), (90, 190, 110))
_CONFUSION_RGB = ((90, 140, 220), (240, 140, 40))


#: The action mask while the rule is quiet: the six robot actions (0-5), not GiveChoice.
#: An immutable tuple of 7 bools: the very object put in ``info["action_mask"]``.
ROBOT_ACTIONS_MASK: tuple[bool, ...] = tuple(a < N_ROBOT_ACTIONS for a in range(N_ACTIONS))
#: The action mask when the rule fires: GiveChoice (6) alone (an immutable tuple, as above).
GIVE_CHOICE_MASK: tuple[bool, ...] = tuple(a == GIVE_CHOICE for a in range(N_ACTIONS))
# The same as read-only arrays, indexed by "the rule fires": what action_masks() copies (a
# copy is 2x faster than np.array(tuple)).
_MASK_ARRAYS = tuple(np.array(m, dtype=bool) for m in (ROBOT_ACTIONS_MASK, GIVE_CHOICE_MASK))
for _m in _MASK_ARRAYS:
    _m.setflags(write=False)


class ReminiscenceTherapyEnv(gym.Env[Any, int]):
    """A robot-led reminiscence-therapy session with a simulated person living with dementia.

    ## Description
    The robot shows a memory trigger (a picture) and talks with the patient about it. Each
    round it picks one of seven conversational actions; the patient's response relevance,
    emotion and confusion change in reply. The patient model is a reconstruction (see
    ``docs/env.md``): a factored, parameterized model compiled into ``P[s, a, s']``, with a
    default persona calibrated to the random-policy statistics of Zhao et al. (the CRL
    paper), personas ``mild`` / ``moderate`` / ``severe``, or a user's own table.

    ## Action Space
    ``Discrete(7)``: 0 EasyPrompt, 1 ModeratePrompt, 2 DifficultPrompt, 3 Repeat, 4 Explain,
    5 Comfort, 6 GiveChoice. GiveChoice lets the patient choose to stop (the episode ends),
    to see a new picture (state back to ``[NR, Neu, No]``) or to continue (state unchanged).
    GiveChoice is never a free choice: the safety rule ``rule``
    ([`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], by default after 2 turns of Neg
    emotion or of confusion) forces it. The env publishes the rule as an action mask in
    sb3-contrib's convention ([`action_masks`][crl_sb3.envs.reminiscence.ReminiscenceTherapyEnv.action_masks]:
    the six robot actions while the rule is quiet, GiveChoice alone when it fires), for
    ``MaskablePPO`` or any masked agent. This class executes any valid action it is given
    (the CRL router applies the rule itself) and reports the streaks in ``info``;
    ``gym.make("ReminiscenceTherapy-v0")`` puts it behind a
    [`Shield`][crl_sb3.envs.shield.Shield] that enforces the rule for every policy
    (``shield=False``: this class bare).

    ## Observation Space
    ``Discrete(18)`` with index ``6*RP + 2*(E+1) + C`` (RP: 0 NR, 1 IR, 2 RR; E: -1 Neg,
    0 Neu, 1 Pos; C: 0 No, 1 Yes), or ``MultiDiscrete([3, 3, 2])`` = ``[RP, E+1, C]`` with
    ``observation_mode="factored"``.

    ## Starting State
    ``[NR, Neu, No]`` (index 2), round 0, the first of 15 pictures shown, streaks 0.

    ## Rewards
    Paper eq. 1-4 on the next state and the action: ``r_resp(RP', a) + r_emotion(E') +
    r_conf(C') + eta + delta*NewTrigger + lambda_stop*EarlyStop + lambda_goal*GoalReached``,
    every term configurable through ``reward``; the components are in ``info``.

    ## Episode End
    Terminated when the patient stops (EarlyStop), when all pictures are used (GoalReached),
    or at the 50-round cap (GoalReached; ``round_cap="truncated"`` reports it as truncation
    instead). Stepping after the end raises an error.

    ## Information
    ``info`` holds ``state`` (label), ``round``, ``triggers_used``, ``neg_streak``,
    ``conf_streak``, ``action`` (name), the events ``new_trigger``, ``early_stop``,
    ``goal_reached``, ``reward_components`` (resp, emotion, confusion, eta, new_trigger,
    early_stop, goal) and ``action_mask``: the mask for the next decision (the values of
    ``action_masks()`` after the step) as an immutable tuple of 7 bools, one of the constants
    [`ROBOT_ACTIONS_MASK`][crl_sb3.envs.reminiscence.ROBOT_ACTIONS_MASK] and
    [`GIVE_CHOICE_MASK`][crl_sb3.envs.reminiscence.GIVE_CHOICE_MASK]. A tuple rather than an
    array: shared by every step at no cost, it still compares by value (``info == other`` keeps
    working) and passes Gymnasium's ``check_env``, which refuses an array shared between steps;
    ``np.asarray(info["action_mask"])`` gives the bool array (Gymnasium's Taxi puts an int8
    array there, for ``action_space.sample(mask)``: use ``env.action_masks().astype(np.int8)``).
    The info of ``reset()`` holds it too (a session starts with both streaks at 0, where no
    rule fires: the six robot actions). The mask does not restrict ``step()``.

    ## Arguments
    :param persona: a persona name (``default``, ``mild``, ``moderate``, ``severe``), a table
        file (``.json`` / ``.npz``), a [`PatientModel`][] or [`PatientParams`][].
    :param params: overrides of the persona's model parameters (``PARAM_SPECS`` names).
    :param reward: a [`RewardConfig`][] or a mapping of reward-term overrides.
    :param n_triggers: pictures available (15).
    :param max_rounds: the round cap (50).
    :param param_noise: std of per-episode Gaussian noise on every model parameter (logit
        scale), redrawn at each reset from the env's seeded generator; 0 disables it.
    :param observation_mode: ``"discrete"`` or ``"factored"``.
    :param round_cap: ``"terminated"`` (default) or ``"truncated"``: how the cap is reported.
    :param render_mode: ``"ansi"``, ``"human"`` or ``"rgb_array"``.
    :param rule: the GiveChoice safety rule the action mask follows
        ([`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], the paper's k = 2 by default);
        ``None``: no rule, the mask is always the six robot actions. It only shapes the mask:
        the env's dynamics and ``step()`` are the same for every rule.

    ## Version History
    * v0: initial version.
    * v0 (same id, same dynamics and rewards): ``action_masks()`` and ``info["action_mask"]``
      added, with the ``rule`` argument.
    * v0 (same id, same dynamics and rewards): ``gym.make`` shields the env by its rule
      (``shield=False``: the bare env).
    """

    metadata = {"render_modes": ["ansi", "human", "rgb_array"], "render_fps": 4}  # noqa: RUF012  (Gymnasium's convention)

    def __init__(
        self,
        persona: str | os.PathLike[str] | PatientModel | PatientParams = "default",
        params: Mapping[str, float] | None = None,
        reward: RewardConfig | Mapping[str, float] | None = None,
        n_triggers: int = 15,
        max_rounds: int = 50,
        param_noise: float = 0.0,
        observation_mode: Literal["discrete", "factored"] = "discrete",
        round_cap: Literal["terminated", "truncated"] = "terminated",
        render_mode: str | None = None,
        rule: GiveChoiceRule | None = DEFAULT_RULE,
    ) -> None:
        for name, value in (("n_triggers", n_triggers), ("max_rounds", max_rounds)):
            if not is_int(value) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not is_finite_number(param_noise) or param_noise < 0:
            raise ValueError(f"param_noise must be a finite number >= 0, got {param_noise!r}")
        if observation_mode not in ("discrete", "factored"):
            raise ValueError(f"observation_mode must be 'discrete' or 'factored', got {observation_mode!r}")
        if round_cap not in ("terminated", "truncated"):
            raise ValueError(f"round_cap must be 'terminated' or 'truncated', got {round_cap!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if rule is not None and not isinstance(rule, GiveChoiceRule):
            raise TypeError(
                f"rule must be a crl_sb3.envs.rule.GiveChoiceRule or None, got {rule!r} of type {type(rule).__name__}"
            )
        self.patient: PatientModel = make_patient(persona, params)
        if param_noise and self.patient.params is None:
            raise ValueError("param_noise needs a parametric persona; a loaded table has no parameters")
        self.reward_config = RewardConfig.from_any(reward)
        self.n_triggers = int(n_triggers)
        self.max_rounds = int(max_rounds)
        self.param_noise = float(param_noise)
        self.observation_mode = observation_mode
        self.round_cap = round_cap
        self.render_mode = render_mode
        self._rule = rule
        self.action_space: spaces.Space[int] = spaces.Discrete(N_ACTIONS)  # type: ignore[assignment]
        self.observation_space: spaces.Space[Any] = (
            spaces.Discrete(N_STATES) if observation_mode == "discrete" else spaces.MultiDiscrete([3, 3, 2])
        )
        self._rewards = self.reward_config.state_table().tolist()
        self._episode_patient = self.patient
        self._load_sampler(self.patient)
        self._start_session()
        self._done = True  # no episode until reset()
        self._has_reset = False  # action_masks() needs a session

    def _start_session(self) -> None:
        self._state = START_STATE
        self._round = 0
        self._triggers = 1
        self._neg = 0
        self._conf = 0
        self._done = False
        self._last_action: int | None = None
        self._last_reward = 0.0

    @property
    def rule(self) -> GiveChoiceRule | None:
        """The GiveChoice rule the action mask follows (``None``: no rule); fixed at construction."""
        return self._rule

    def _fires(self) -> bool:
        rule = self._rule
        return rule is not None and rule.fires(self._neg, self._conf)

    def action_masks(self) -> np.ndarray:
        """The allowed actions now, in sb3-contrib's convention (what ``MaskablePPO`` reads).

        The six robot actions (0-5) while ``rule`` is quiet; GiveChoice (6) alone when it fires
        for the current streaks (``rule.fires(neg_streak, conf_streak)``); with ``rule=None``
        always the six robot actions. A guide for the agent: ``step()`` does not enforce it.
        After the episode's end it is the mask of the final state (no action can be taken
        before ``reset()``).

        :return: a new bool array of shape ``(7,)``, ``True`` = allowed (the caller's to keep
            or change; ``info["action_mask"]`` holds the same values as a tuple).
        :raises RuntimeError: before the first ``reset()`` (there is no session yet).
        """
        if not self._has_reset:
            raise RuntimeError("action_masks() called before reset(); call reset() first")
        # a copy (0.4 us), not the constant: torch warns when a read-only array reaches
        # predict(action_masks=...), and the caller may keep or change what it gets
        return _MASK_ARRAYS[1 if self._fires() else 0].copy()

    # -- the tabular model ---------------------------------------------------------------
    def _load_sampler(self, patient: PatientModel) -> None:
        # cumulative rows as Python lists: bisect on them is the fastest sampler here
        cum, choice = patient.cumulative_tables()
        self._cum = cum.tolist()
        self._choice_cum = choice.tolist()
        self._episode_patient = patient

    @property
    def dynamics(self) -> PatientModel:
        """The compiled patient of the current episode (the persona's unless noise is on)."""
        return self._episode_patient

    @property
    def P(self) -> dict[int, dict[int, list[tuple[float, int, float, bool]]]]:
        """Gymnasium's toy-text convention: ``P[s][a] = [(prob, next_state, reward, terminated)]``.

        Per round, without the round cap and the trigger count (which need the augmented
        state of [`SessionModel`][crl_sb3.envs.session.SessionModel]). For GiveChoice the three
        outcomes appear as separate entries (stop, new trigger, continue).
        """
        pm = self._episode_patient
        r = self.reward_config
        table = self._rewards
        out: dict[int, dict[int, list[tuple[float, int, float, bool]]]] = {}
        for s in range(N_STATES):
            out[s] = {}
            for a in range(N_ROBOT_ACTIONS):
                out[s][a] = [(float(p), sp, table[sp][a], False) for sp, p in enumerate(pm.transitions[s, a]) if p > 0]
            stop, new, cont = (float(x) for x in pm.give_choice[s])
            outcomes = [
                (stop, s, table[s][GIVE_CHOICE] + r.lambda_stop, True),
                (new, START_STATE, table[START_STATE][GIVE_CHOICE] + r.delta, False),
                (cont, s, table[s][GIVE_CHOICE], False),
            ]
            out[s][GIVE_CHOICE] = [o for o in outcomes if o[0] > 0]
        return out

    def causal_graph(self) -> GroundTruthGraph:
        """The ground-truth causal graph of the current patient model.

        :return: a [`GroundTruthGraph`][crl_sb3.envs.truth.GroundTruthGraph] over RP_t, E_t, C_t, A_t,
            RP_t1, E_t1, C_t1 and Reward.
        """
        return ground_truth_graph(self._episode_patient, self.reward_config)

    # -- Gymnasium API -------------------------------------------------------------------
    def _observation(self) -> Any:
        s = self._state
        if self.observation_mode == "discrete":
            return s
        return np.array(_FACTORS[s], dtype=np.int64)

    def _info(self) -> dict[str, Any]:
        return {
            "state": STATE_LABELS[self._state],
            "round": self._round,
            "triggers_used": self._triggers,
            "neg_streak": self._neg,
            "conf_streak": self._conf,
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start a session at ``[NR, Neu, No]`` with the first picture.

        :param seed: seeds the env's generator (the only source of randomness).
        :param options: unused; accepted for API compatibility.
        """
        super().reset(seed=seed)
        if self.param_noise:
            assert self.patient.params is not None
            noisy = perturbed(self.patient.params, self.param_noise, self.np_random)
            self._load_sampler(compile_params(noisy, name=f"{self.patient.name}+noise"))
        self._start_session()
        self._has_reset = True
        if self.render_mode == "human":
            self.render()
        info = self._info()
        info["action_mask"] = ROBOT_ACTIONS_MASK  # streaks at 0: the rule is quiet
        return self._observation(), info

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Execute one robot action.

        :param action: an integer in ``[0, 7)``.
        """
        if self._done:
            raise RuntimeError("step() called on a finished episode (or before reset()); call reset() first")
        a = action if type(action) is int and 0 <= action < N_ACTIONS else validate_action(action)
        s = self._state
        r = self.reward_config
        u = self.np_random.random()
        new_trigger = early_stop = goal = all_used = False
        if a != GIVE_CHOICE:
            row = self._cum[s][a]
            s_next = bisect_right(row, u)
            if s_next >= N_STATES:  # u can equal the last cumulative value only through rounding
                s_next = N_STATES - 1
        else:
            outcome = bisect_right(self._choice_cum[s], u)
            s_next = s
            if outcome == STOP:
                early_stop = True
            elif outcome == NEW_TRIGGER:
                if self._triggers < self.n_triggers:
                    self._triggers += 1
                    s_next = START_STATE
                    new_trigger = True
                else:
                    goal = all_used = True  # all pictures used: the session is complete
            # CONTINUE: state unchanged
        self._round += 1
        self._neg, self._conf = next_streaks(self._neg, self._conf, a, s_next)
        at_cap = self._round >= self.max_rounds and not early_stop
        if at_cap:
            goal = True
        rp, e1, c = _FACTORS[s_next]
        resp = r.response(rp, a)
        emo = r.emotion(e1 - 1)
        conf = r.confusion(c)
        ev_new = r.delta if new_trigger else 0.0
        ev_stop = r.lambda_stop if early_stop else 0.0
        ev_goal = r.lambda_goal if goal else 0.0
        reward = resp + emo + conf + r.eta + ev_new + ev_stop + ev_goal
        self._state = s_next
        # the cap is the only end that round_cap="truncated" reports as truncation
        truncated = at_cap and not all_used and self.round_cap == "truncated"
        terminated = (early_stop or goal) and not truncated
        self._done = terminated or truncated
        self._last_action = a
        self._last_reward = reward
        info = self._info()
        info["action"] = ACTION_NAMES[a]
        info["new_trigger"] = new_trigger
        info["early_stop"] = early_stop
        info["goal_reached"] = goal
        info["reward_components"] = {
            "resp": resp,
            "emotion": emo,
            "confusion": conf,
            "eta": r.eta,
            "new_trigger": ev_new,
            "early_stop": ev_stop,
            "goal": ev_goal,
        }
        # inline (not _fires()): one method call less per step of the benchmarked hot path
        rule = self._rule
        info["action_mask"] = (
            GIVE_CHOICE_MASK if rule is not None and rule.fires(self._neg, self._conf) else ROBOT_ACTIONS_MASK
        )
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, truncated, info

    def render(self) -> str | np.ndarray | None:
        """A one-line text view of the session (``ansi`` returns it, ``human`` prints it), or
        with ``rgb_array`` a 48x240 picture: three blocks coloured by relevance, emotion and
        confusion, and a bar for the rounds played (what video recorders need)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='ansi' or 'human'")
            return None
        s = self._state
        rp, e1, c = _FACTORS[s]
        if self.render_mode == "rgb_array":
            image = np.full((48, 240, 3), 255, dtype=np.uint8)
            image[2:38, 4:76] = _RELEVANCE_RGB[rp]
            image[2:38, 84:156] = _EMOTION_RGB[e1]
            image[2:38, 164:236] = _CONFUSION_RGB[c]
            image[42:46, 4 : 4 + int(232 * self._round / self.max_rounds)] = (60, 60, 60)
            return image
        last = "-" if self._last_action is None else ACTION_NAMES[self._last_action]
        text = (
            f"round {self._round:2d}/{self.max_rounds} | picture {self._triggers}/{self.n_triggers} | "
            f"{STATE_LABELS[s]:<10} ({_RELEVANCE_TEXT[rp]}, {_EMOTION_TEXT[e1]}, "
            f"{'confused' if c else 'not confused'}) | last action {last} | "
            f"reward {self._last_reward:+.2f} | streaks neg {self._neg} conf {self._conf}"
        )
        if self.render_mode == "ansi":
            return text + "\n"
        print(text)
        return None
