# Hyperparameters for `python -m agents.train`, keyed by env id.
#
# `env`: how the training env is built (gym.make keyword arguments and the episode length).
# `obs_scale`: fixed per-component factors applied to the observation
#   [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s, d m, i A] before the network; folded into the
#   exported first layer, so the deployed policy takes the raw observation.
# `randomization`: domain randomization drawn at every reset (agents/wrappers.py).
# `ppo`, `sac`: keyword arguments of the stable-baselines3 algorithm, plus `n_envs`
#   (training envs in one DummyVecEnv), `reward_scale` (factor on the training envs' reward,
#   default 1) and `policy_kwargs.net_arch`.
# `eval`: EvalCallback period (env steps, summed over the training envs) and episodes.
RotaryPendulumExtensible-v0:
  env:
    obs_mode: state
    control_dt: 0.01     # s: 10 physics steps of 1 ms per decision (docs/learning.md)
    physics_dt: 0.001    # s: the paper's T
    episode_seconds: 20.0
    sensors: realistic
  obs_scale: [1.0, 0.2, 5.0, 0.5, 2.0, 0.1]
  randomization:
    nominal_fraction: 0.3
    extension_max: 0.55   # m: just past the nominal gain's stability limit (0.53 m); stroke 0.60
    extension_profiles: [constant, ramp, step, sinusoid, random_steps]
    params:
      torque_constant: [0.45, 0.55]
      arm_viscous: [0.010, 0.020]
      pendulum_viscous: [0.003, 0.007]
      arm_coulomb: [0.03, 0.07]
    sensors:
      current_noise_std: [0.01, 0.04]
      current_offset: [-0.02, 0.02]
  eval:
    eval_freq: 20000
    n_eval_episodes: 5
    checkpoint_freq: 100000
  ppo:
    n_envs: 8
    n_steps: 256
    batch_size: 256
    n_epochs: 10
    learning_rate: 0.0003
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs:
      net_arch: [64, 64]
      log_std_init: -0.5
  sac:
    n_envs: 1
    # Training reward × 50 (training envs only): the env's reward is ~0.02 per 10 ms step,
    # which SAC's entropy term (initial coefficient 1) would swamp; PPO normalizes advantages.
    reward_scale: 50.0
    learning_rate: 0.00073
    buffer_size: 300000
    learning_starts: 10000
    batch_size: 256
    tau: 0.02
    gamma: 0.98
    # 8 gradient steps every 8 env steps: the same update ratio as 1/1, fewer Python round trips.
    train_freq: 8
    gradient_steps: 8
    ent_coef: auto
    policy_kwargs:
      net_arch: [64, 64]
