# PPO hyperparameters in rl-baselines3-zoo's layout (keyed by env id), read by both
#   python -m agents.train --algo ppo
#   python -m rl_zoo3.train --algo ppo --env RotaryPendulumExtensibleRL-v0 --gym-packages rip_env \
#       -conf agents/config/ppo.yml
#
# The env id RotaryPendulumExtensibleRL-v0 (rip_env.rl) is RotaryPendulumExtensible-v0 at a
# 10 ms control period (10 physics steps of 1 ms; docs/learning.md), the "state" observation
# [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s, d m, i A] from realistic sensors, scaled by the fixed
# factors rip_env.rl.OBS_SCALE = [1.0, 0.2, 5.0, 0.5, 2.0, 0.1] (folded into the exported first
# layer, so the deployed policy takes the raw observation), 20 s episodes, and the motor current
# [A] in [-10, 10] as action. env_kwargs go to gym.make (plain values: params and sensors as
# mappings of fields). env_wrapper: domain randomization drawn at every reset
# (agents/wrappers.py). The remaining keys are stable-baselines3 PPO arguments.
RotaryPendulumExtensibleRL-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 8
  normalize: false
  env_kwargs: {}
  env_wrapper:
    - agents.wrappers.DomainRandomization:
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
