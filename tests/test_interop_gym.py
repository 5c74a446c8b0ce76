"""The gymnasium environments (fosmc.interop.gym, fosmc.interop.gym_vector).

Oracles: ``fosmc.simulate`` itself (the residual environment with a ≡ 0 is the simulated
closed loop), the reward recomputed from the info and from a simulated Result, the single
environment for the batched one, gymnasium's own ``check_env``.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import fosmc  # noqa: E402
from fosmc.interop import gym as fg  # noqa: E402
from fosmc.interop import gym_vector as fv  # noqa: E402


def short(final: float = 0.2, **overrides):
    return fosmc.load_scenario("paper").replace({"time.final": final, **overrides})


def test_check_env_passes_on_the_model_plant_torques_and_residual():
    for controller in (None, "proposed", "ntsmc"):
        env = gymnasium.make(fg.ENV_ID, scenario=short(), controller=controller)
        check_env(env.unwrapped)  # -W error: any warning of the checker fails the test
        env.close()


def test_check_env_passes_on_mujoco():
    env = gymnasium.make(fg.ENV_ID, scenario=short(0.02), plant="mujoco", controller="proposed")
    check_env(env.unwrapped)
    env.close()


def test_make_finds_the_environment_by_module_path_without_an_import():
    code = ("import gymnasium, sys; env = gymnasium.make('fosmc.interop.gym:fosmc/Tracking-v0', scenario='paper'); "
            "obs, _ = env.reset(seed=0); assert obs.shape == (10,); "
            "envs = gymnasium.make_vec('fosmc.interop.gym:fosmc/Tracking-v0', num_envs=3); "
            "assert type(envs).__name__ == 'TrackingVectorEnv', type(envs); print('ok')")
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


@pytest.mark.parametrize("plant, integrator", [("model", "rk4"), ("model", "rk45"), ("mujoco", "rk4")])
def test_zero_residual_reproduces_simulate(plant, integrator):
    scn = short(0.3 if (plant, integrator) == ("model", "rk4") else 0.05, **{"time.integrator": integrator})
    res = fosmc.simulate(scn.replace({"plant.kind": plant}), "proposed")
    env = fg.TrackingEnv(scn, "proposed", plant=plant)
    obs, info = env.reset(options={"scenario_seed": scn.seed})
    np.testing.assert_array_equal(obs[:2], res.error[0, 0].astype(np.float32))
    taus, errors = [], []
    for n in range(scn.time.n_steps):
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        taus.append(info["tau"])
        errors.append(info["error"])
        assert not terminated and truncated == (n == scn.time.n_steps - 1)
    # The same controller, torque map, RK4 and τ_d: equal to rounding (the torques' last bits may differ).
    np.testing.assert_allclose(np.array(taus), res.tau[:-1, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(errors), res.error[1:, 0], rtol=0, atol=1e-12)
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.zeros(2, dtype=np.float32))


def test_reward_is_the_documented_cost_and_sums_to_the_simulated_integral():
    scn = short(0.5)
    w, lam = (2.0, 0.5), 1e-2
    env = fg.TrackingEnv(scn, "proposed", error_weights=w, torque_weight=lam)
    env.reset(options={"scenario_seed": scn.seed})
    total = 0.0
    for _ in range(scn.time.n_steps):
        _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        e, tau = info["error"], info["tau"]
        assert reward == pytest.approx(-scn.time.step * (w[0] * e[0] ** 2 + w[1] * e[1] ** 2 + lam * tau @ tau),
                                       rel=1e-12, abs=0)
        total += reward
    res = fosmc.simulate(scn, "proposed")  # independent: the recorded series
    e, tau = res.error[1:, 0], res.tau[:-1, 0]
    expected = -scn.time.step * np.sum(w[0] * e[:, 0] ** 2 + w[1] * e[:, 1] ** 2 + lam * np.sum(tau**2, axis=1))
    assert total == pytest.approx(expected, rel=1e-9)


def test_observation_holds_the_documented_quantities():
    scn = short(0.1)
    env = fg.TrackingEnv(scn)
    obs, _ = env.reset(seed=3)
    assert [name for name, _ in fg.OBSERVATION][:2] == ["error_y", "error_theta"] and len(fg.OBSERVATION) == 10
    np.testing.assert_array_equal(obs[:2], np.float32(scn.initial.error))
    for n in range(1, 6):
        obs, _, _, _, info = env.step(np.array([0.3, -0.2], dtype=np.float32))
        ref = env.task.reference[n]
        x = info["x"]  # the true state: without sensor noise the measurement is exact
        y_dot, th_dot = x[3] * np.sin(x[2]), x[4]
        expected = [ref[0, 0] - x[1], ref[0, 1] - x[2], ref[1, 0] - y_dot, ref[1, 1] - th_dot, y_dot, th_dot, x[2],
                    ref[2, 0], ref[2, 1], n / scn.time.n_steps]
        np.testing.assert_array_equal(obs, np.float32(expected))
        np.testing.assert_array_equal(info["tau"], 10.0 * np.array([0.3, -0.2], dtype=np.float32).astype(float))
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)


def test_seeded_episodes_are_bit_identical_and_seeds_differ():
    def episode(seed):
        env = fg.TrackingEnv(short(0.1), randomize=True)
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        out = [obs]
        for _ in range(50):
            obs, reward, *_ = env.step(env.action_space.sample())
            out += [obs, np.array([reward])]
        return np.concatenate(out), env.problem

    a, pa = episode(11)
    b, pb = episode(11)
    c, pc = episode(12)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    # randomize draws the true robot from [uncertainty]: the seed fixes it
    mass = lambda p: float(p.plant.params.mass[0])  # noqa: E731
    assert mass(pa) == mass(pb) != mass(pc)


def test_stop_rules_terminate_with_the_bound_cost():
    scn = short(1.0, **{"stop.max_error": [0.35, 3.0]})
    env = fg.TrackingEnv(scn)
    env.reset(seed=0)
    for n in range(1, scn.time.n_steps + 1):
        obs, reward, terminated, truncated, info = env.step(np.array([-1.0, -1.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and not truncated and "stop.max_error" in info["stop"]
    remaining = scn.time.n_steps - n + 1
    bound = 0.35**2 + 3.0**2
    tau = info["tau"]
    assert reward == pytest.approx(-scn.time.step * (1e-3 * tau @ tau + remaining * bound), rel=1e-12)
    assert env.observation_space.contains(obs)
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2, dtype=np.float32))


def test_bad_options_are_refused_with_the_name():
    with pytest.raises(ValueError, match="`controller`"):
        fg.TrackingEnv(short(), controller="nonsense")
    with pytest.raises(ValueError, match="`randomize`"):
        fg.TrackingEnv("nominal", randomize=True)  # a scenario without [uncertainty]
    with pytest.raises(ValueError, match="`action_scale`"):
        fg.TrackingEnv(short(**{"actuator.torque_limit": None}))
    with pytest.raises(ValueError, match="`plant`"):
        fg.TrackingEnv(short(), plant="bullet")
    with pytest.raises(ValueError, match="`error_weights`"):
        fg.TrackingEnv(short(), error_weights=(1.0, -1.0))
    env = fg.TrackingEnv(short())
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="scenario_seed"):
        env.reset(options={"scenario_seed": -1})
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"seed": 1})


# ---------------------------------------------------------------------------- the batched environment
def test_make_vec_builds_the_batched_environment():
    envs = gymnasium.make_vec(fg.ENV_ID, num_envs=5, scenario=short())
    assert isinstance(envs, fv.TrackingVectorEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (5, 10) and obs.dtype == np.float32 and envs.observation_space.contains(obs)
    assert envs.single_action_space == gymnasium.spaces.Box(-1, 1, (2,), np.float32)


def test_each_robot_of_the_batch_is_the_single_environment_across_autoresets():
    """Every sub-environment, episode after episode (next-step autoreset), equals TrackingEnv
    reset with that episode's scenario seed: the same kernels, τ_d's multisine by angle
    addition instead of libm (a few ulps), so the float32 observations agree to their rounding."""
    scn = short(0.05, **{"stop.max_error": [0.6, 3.0]})
    B = 4
    envs = fv.TrackingVectorEnv(B, scn)
    obs, _ = envs.reset(seed=5)
    singles = [fg.TrackingEnv(scn) for _ in range(B)]
    for b, env in enumerate(singles):
        o, _ = env.reset(options={"scenario_seed": int(envs.episode_seeds[b])})
        assert o.tobytes() == obs[b].tobytes()
    rng = np.random.default_rng(0)
    ended = np.zeros(B, dtype=bool)
    episodes = 0
    for _ in range(3 * scn.time.n_steps):
        actions = rng.uniform(-1, 1, (B, 2)).astype(np.float32)
        obs, reward, terminated, truncated, _ = envs.step(actions)
        for b, env in enumerate(singles):
            if ended[b]:  # next-step autoreset: a new episode, reward 0
                o, _ = env.reset(options={"scenario_seed": int(envs.episode_seeds[b])})
                assert o.tobytes() == obs[b].tobytes() and reward[b] == 0 and not terminated[b] and not truncated[b]
                # (a first observation has no τ_d in it yet: bit-equal)
                ended[b] = False
                episodes += 1
                continue
            o, r, te, tr, _ = env.step(actions[b])
            np.testing.assert_allclose(o, obs[b], rtol=1e-6, atol=1e-7)
            assert r == pytest.approx(reward[b], rel=1e-9) and (te, tr) == (terminated[b], truncated[b])
            ended[b] = te or tr
    assert episodes >= B  # every robot went through at least one autoreset


@pytest.mark.parametrize("overrides", [{}, {"time.substeps": 2},
                                       {"disturbance.terms": [{"kind": "noise", "std": [0.3, 0.3, 0.1], "cutoff": 5.0}]},
                                       {"disturbance.terms": []}])
def test_batched_disturbance_stays_with_the_single_environment_over_blocks(overrides):
    """1.5 s (three of the multisine's 512-period anchor blocks): the true states of the batch
    and of TrackingEnv, driven alike, agree to rounding (τ_d by angle addition vs libm), with
    RK4 substeps, a multisine alone and no τ_d at all."""
    scn = short(1.5, **overrides)
    envs = fv.TrackingVectorEnv(2, scn)
    envs.reset(seed=2)
    singles = [fg.TrackingEnv(scn) for _ in range(2)]
    for b, env in enumerate(singles):
        env.reset(options={"scenario_seed": int(envs.episode_seeds[b])})
    action = np.array([[0.05, 0.02], [0.0, 0.01]], dtype=np.float32)
    worst = 0.0
    for _ in range(scn.time.n_steps):
        envs.step(action)
        x = np.array([env.step(action[b])[4]["x"] for b, env in enumerate(singles)])
        worst = max(worst, float(np.max(np.abs(envs.state - x))))
    assert envs.episode_steps.tolist() == [scn.time.n_steps] * 2
    assert worst < 1e-12


def test_batched_steps_do_not_depend_on_threads_or_batch_neighbours():
    scn = short(0.2)  # one episode (150 of its 200 steps): after an autoreset B decides which realisation comes next

    def roll(threads, B):
        envs = fv.TrackingVectorEnv(B, scn, threads=threads, pool=64)
        envs.reset(seed=9)
        rng = np.random.default_rng(1)
        out = []
        for _ in range(150):
            obs, reward, *_ = envs.step(rng.uniform(-1, 1, (8, 2)).astype(np.float32)[:B])
            out.append(np.concatenate([obs[:2].ravel(), reward[:2]]))
        return np.array(out), envs.episode_seeds[:2].copy()

    one, seeds = roll(1, 8)
    two, seeds2 = roll(2, 8)
    small, seeds3 = roll(1, 3)  # the first two robots, fewer neighbours: the same pool seeds, the same bits
    assert one.tobytes() == two.tobytes() == small.tobytes()
    assert np.array_equal(seeds, seeds2) and np.array_equal(seeds, seeds3)


def test_batched_sensor_noise_is_seeded():
    scn = short(0.05, **{"sensor.noise_chi": [0.01, 0.01]})
    a = fv.TrackingVectorEnv(3, scn)
    b = fv.TrackingVectorEnv(3, scn)
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    assert oa.tobytes() == ob.tobytes()
    assert not np.allclose(oa[:, :2], np.float32(scn.initial.error))  # the noise is there


def test_batched_environment_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="`controller`"):
        fv.TrackingVectorEnv(2, short(), controller="proposed")
    with pytest.raises(ValueError, match="mujoco|MuJoCo"):
        fv.TrackingVectorEnv(2, short(), plant="mujoco")
    with pytest.raises(ValueError, match="`time.integrator`"):
        fv.TrackingVectorEnv(2, short(**{"time.integrator": "rk45"}))
    with pytest.raises(ValueError, match="`num_envs`"):
        fv.TrackingVectorEnv(0, short())
    with pytest.raises(ValueError, match="`pool`"):
        fv.TrackingVectorEnv(8, short(), pool=4)
    envs = fv.TrackingVectorEnv(2, short())
    with pytest.raises(RuntimeError, match="before reset"):
        envs.step(np.zeros((2, 2)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="`actions`"):
        envs.step(np.zeros((3, 2)))


def test_batched_randomized_realisations_are_the_single_environments():
    scn = short(0.1)
    envs = fv.TrackingVectorEnv(3, scn, randomize=True)
    obs, _ = envs.reset(seed=8)
    singles = [fg.TrackingEnv(scn, randomize=True) for _ in range(3)]
    first = [env.reset(options={"scenario_seed": int(k)})[0] for env, k in zip(singles, envs.episode_seeds)]
    np.testing.assert_array_equal(obs, np.array(first))  # the drawn initial errors
    masses = {float(env.problem.plant.params.mass[0]) for env in singles}
    assert len(masses) == 3  # three draws of the true robot
    action = np.full((3, 2), 0.2, dtype=np.float32)
    for _ in range(scn.time.n_steps - 1):
        envs.step(action)
        x = np.array([env.step(action[b])[4]["x"] for b, env in enumerate(singles)])
        np.testing.assert_allclose(envs.state, x, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- the full-pose task (plane paths)
def short_pose(name: str = "circle", final: float = 0.2, **overrides):
    return fosmc.load_scenario(name).replace({"time.final": final, **overrides})


@pytest.mark.parametrize("name", ["circle", "lemniscate"])
def test_make_on_a_plane_path_passes_check_env_with_torques_and_a_pose_residual(name):
    for controller in (None, "pose_fosmc", "kanayama_pd"):
        env = gymnasium.make(fg.ENV_ID, scenario=short_pose(name), controller=controller)
        assert env.unwrapped.task.task == "pose" and env.unwrapped.task.names == fg.POSE_OBSERVATION
        check_env(env.unwrapped)
        env.close()


def test_check_env_passes_on_mujoco_on_a_plane_path():
    env = gymnasium.make(fg.ENV_ID, scenario=short_pose(final=0.02), plant="mujoco", controller="backstepping")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("plant, controller", [("model", "pose_fosmc"), ("model", "backstepping"),
                                               ("mujoco", "kanayama_pd")])
def test_zero_residual_on_a_pose_controller_reproduces_simulate(plant, controller):
    """The env drives the plant through the same Stepper tables as simulate's driver: bit-equal."""
    scn = short_pose(final=0.3 if plant == "model" else 0.05)
    res = fosmc.simulate(scn.replace({"plant.kind": plant}), controller)
    env = fg.TrackingEnv(scn, controller, plant=plant)
    obs, _ = env.reset(options={"scenario_seed": scn.seed})
    np.testing.assert_array_equal(obs[:3], res.series["pose_error"][0, 0].astype(np.float32))
    taus, errors, xs = [], [], []
    for n in range(scn.time.n_steps):
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        taus.append(info["tau"])
        errors.append(info["error"])
        xs.append(info["x"])
        assert not terminated and truncated == (n == scn.time.n_steps - 1)
    np.testing.assert_array_equal(np.array(taus), res.tau[:-1, 0])
    np.testing.assert_allclose(np.array(errors), res.series["pose_error"][1:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.array(xs), res.x[1:, 0], rtol=0, atol=1e-15)


def test_pose_observation_and_reward_are_the_documented_ones():
    scn = short_pose(final=0.1)
    w, lam = (2.0, 0.5), 1e-2
    env = fg.TrackingEnv(scn, error_weights=w, torque_weight=lam)
    obs, _ = env.reset(seed=1)
    assert [name for name, _ in fg.POSE_OBSERVATION][:3] == ["error_x", "error_y", "error_theta"]
    for n in range(1, 6):
        obs, reward, _, _, info = env.step(np.array([0.4, 0.1], dtype=np.float32))
        x, ref = info["x"], env.task.reference[n]  # no sensor noise: the measurement is the true state
        # Kanayama's error in the robot frame, by fosmc.pose (numpy) as an independent oracle
        e = fosmc.pose.pose_error(x[:3], ref[:3])
        np.testing.assert_allclose(obs[:3], np.float32(e), rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(obs[3:5], np.float32(x[3:5]))
        np.testing.assert_array_equal(obs[5:9], np.float32(ref[3:7]))
        assert obs[9] == np.float32(n / scn.time.n_steps) and env.observation_space.contains(obs)
        tau = info["tau"]
        expected = -scn.time.step * (w[0] * (e[0] ** 2 + e[1] ** 2) + w[1] * e[2] ** 2 + lam * tau @ tau)
        assert reward == pytest.approx(expected, rel=1e-12)


def test_pose_stop_rule_terminates_with_the_bound_cost():
    scn = short_pose(final=2.0, **{"stop.max_error": [0.35, 3.0]})
    env = fg.TrackingEnv(scn)
    env.reset(seed=0)
    for n in range(1, scn.time.n_steps + 1):
        _, reward, terminated, truncated, info = env.step(np.array([-1.0, 1.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and not truncated and "stop.max_error" in info["stop"]
    assert np.hypot(*info["error"][:2]) > 0.35
    tau = info["tau"]
    remaining = scn.time.n_steps - n + 1
    assert reward == pytest.approx(-scn.time.step * (1e-3 * tau @ tau + remaining * (0.35**2 + 3.0**2)), rel=1e-12)


def test_a_controller_of_the_other_task_is_refused_naming_the_argument():
    with pytest.raises(ValueError, match="`controller` 'proposed' solves the chart task.*pose_fosmc"):
        fg.TrackingEnv(short_pose(), controller="proposed")
    with pytest.raises(ValueError, match="`controller` 'pose_fosmc' solves the pose task.*proposed"):
        fg.TrackingEnv(short(), controller="pose_fosmc")


@pytest.mark.parametrize("name", ["circle", "lemniscate"])
def test_batched_pose_robots_are_the_single_environment(name):
    """The compiled pose step against TrackingEnv, over autoresets: states to rounding (τ_d by
    angle addition vs libm), observations to float32 rounding, the same stops."""
    scn = short_pose(name, 0.05, **{"stop.max_error": [0.3004, 3.0]})
    B = 3
    envs = fv.TrackingVectorEnv(B, scn)
    obs, _ = envs.reset(seed=5)
    assert obs.shape == (B, 10) and envs.observation_space.contains(obs)
    singles = [fg.TrackingEnv(scn) for _ in range(B)]
    for b, env in enumerate(singles):
        o, _ = env.reset(options={"scenario_seed": int(envs.episode_seeds[b])})
        assert o.tobytes() == obs[b].tobytes()
    rng = np.random.default_rng(0)
    ended = np.zeros(B, dtype=bool)
    stops = 0
    for _ in range(3 * scn.time.n_steps):
        actions = rng.uniform(-1, 1, (B, 2)).astype(np.float32)
        obs, reward, terminated, truncated, _ = envs.step(actions)
        for b, env in enumerate(singles):
            if ended[b]:
                o, _ = env.reset(options={"scenario_seed": int(envs.episode_seeds[b])})
                assert o.tobytes() == obs[b].tobytes() and reward[b] == 0
                ended[b] = False
                continue
            o, r, te, tr, info = env.step(actions[b])
            np.testing.assert_allclose(o, obs[b], rtol=1e-6, atol=1e-7)
            assert r == pytest.approx(reward[b], rel=1e-9) and (te, tr) == (terminated[b], truncated[b])
            stops += int(te)
            ended[b] = te or tr
    assert stops >= 1  # the position error grows past 0.3004 m within an episode: the stop test ran both ways


def test_batched_pose_sensor_noise_is_seeded():
    scn = short_pose(final=0.05, **{"sensor.noise_pose": [0.01, 0.01, 0.01]})
    oa, _ = fv.TrackingVectorEnv(3, scn).reset(seed=4)
    ob, _ = fv.TrackingVectorEnv(3, scn).reset(seed=4)
    assert oa.tobytes() == ob.tobytes()
    clean, _ = fv.TrackingVectorEnv(3, short_pose(final=0.05)).reset(seed=4)
    assert not np.allclose(oa[:, :3], clean[:, :3])
