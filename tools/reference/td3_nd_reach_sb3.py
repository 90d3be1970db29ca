"""Independent reference for the learners: stable-baselines3's TD3 on an N-dimensional point
reaching task (the 2-D task of policy/tests/learners_point generalised to N dimensions: a point
and a goal uniform in [-1, 1]^N at least 0.2 apart, each step moves 0.1 * action per axis,
reward minus the distance after the move, reached within 0.1 (terminal), 50 steps (truncated)),
with prophet's TD3 defaults (lr 3e-4, gamma 0.97, tau 0.005, batch 256, policy delay 2, target
noise 0.2 clipped at 0.5, exploration noise 0.1, 500 warm-up steps, 64-64 networks).
Prints the deterministic success over 100 held-out episodes.

Usage: python3 tools/reference/td3_nd_reach_sb3.py N STEPS
Set-up (Python 3.11): a venv with the CPU parts of the torch 2.13.0 wheel that scripts/libtorch.sh
downloads (`pip install --no-deps .libtorch/wheels/*.whl`), `pip install numpy gymnasium
cloudpickle pandas matplotlib sympy networkx jinja2 filelock fsspec typing-extensions` and
`pip install --no-deps stable-baselines3`. The wheel's libtorch_python links the CUDA libraries
(cudnn, cublas, ...), which are not installed: empty stand-ins named like them on
LD_LIBRARY_PATH, with lazy binding below, let it load and run on the CPU.
"""
import sys, os
sys.setdlopenflags(os.RTLD_LAZY | os.RTLD_GLOBAL)
import numpy as np, torch, gymnasium as gym
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise
torch.set_num_threads(1)

class NdReach(gym.Env):
    """Point in [-1,1]^n, goal, move 0.1*a per axis, reached within 0.1 (terminates), 50 steps
    (truncates), reward -distance after the move."""
    def __init__(self, n, seed):
        self.n = n; self.rng = np.random.default_rng(seed)
        self.observation_space = spaces.Box(-2, 2, (2 * n,), np.float32)
        self.action_space = spaces.Box(-1, 1, (n,), np.float32)
    def obs(self): return np.concatenate([self.p, self.g - self.p]).astype(np.float32)
    def reset(self, seed=None, options=None):
        while True:
            self.p = self.rng.uniform(-1, 1, self.n); self.g = self.rng.uniform(-1, 1, self.n)
            if np.linalg.norm(self.g - self.p) > 0.2: break
        self.t = 0; return self.obs(), {}
    def step(self, a):
        self.p = np.clip(self.p + 0.1 * np.clip(a, -1, 1), -1, 1); self.t += 1
        d = np.linalg.norm(self.g - self.p)
        return self.obs(), -d, bool(d < 0.1), self.t >= 50, {}

n, steps = int(sys.argv[1]), int(sys.argv[2])
env = NdReach(n, 1)
model = TD3("MlpPolicy", env, learning_rate=3e-4, buffer_size=1_000_000, learning_starts=500, batch_size=256,
            tau=0.005, gamma=0.97, train_freq=1, gradient_steps=1, policy_delay=2, target_policy_noise=0.2,
            target_noise_clip=0.5, action_noise=NormalActionNoise(np.zeros(n), 0.1 * np.ones(n)),
            policy_kwargs=dict(net_arch=[64, 64]), seed=1, device="cpu", verbose=0)
model.learn(total_timesteps=steps)
held = NdReach(n, 10_001); ok = 0
for _ in range(100):
    o, _ = held.reset()
    for _ in range(50):
        o, r, term, trunc, _ = held.step(model.predict(o, deterministic=True)[0])
        if term: ok += 1; break
        if trunc: break
print(f"SB3 TD3 n {n} steps {steps}: success {ok/100}")
