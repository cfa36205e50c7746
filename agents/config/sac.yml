# SAC hyperparameters in rl-baselines3-zoo's layout (keyed by env id), read by both
#   python -m agents.train --algo sac
#   python -m rl_zoo3.train --algo sac --env RotaryPendulumExtensibleRL-v0 --gym-packages rip_env \
#       -conf agents/config/sac.yml
#
# The env and the randomization are those of agents/config/ppo.yml (see there). RewardScale
# multiplies the training envs' reward by 50: the env's reward is ~0.02 per 10 ms step, which
# SAC's entropy term (initial coefficient 1) would swamp; PPO normalizes advantages instead.
# Evaluations and the shipped scores use the env's own reward.
RotaryPendulumExtensibleRL-v0:
  n_timesteps: 250000
  policy: MlpPolicy
  n_envs: 1
  normalize: false
  env_kwargs: {}
  env_wrapper:
    - agents.wrappers.DomainRandomization:
        nominal_fraction: 0.3
        extension_max: 0.55
        extension_profiles: [constant, ramp, step, sinusoid, random_steps]
        params:
          torque_constant: [0.45, 0.55]
          arm_viscous: [0.010, 0.020]
          pendulum_viscous: [0.003, 0.007]
          arm_coulomb: [0.03, 0.07]
        sensors:
          current_noise_std: [0.01, 0.04]
          current_offset: [-0.02, 0.02]
    - agents.wrappers.RewardScale:
        scale: 50.0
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
