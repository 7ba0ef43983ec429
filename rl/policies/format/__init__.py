"""Policies saved without pickle: safetensors weights plus a JSON of the architecture.

Beside each SB3 zip ``rl train`` writes (``model.zip``, ``best_model.zip``,
``checkpoints/ppo_N_steps.zip``) it writes ``X.safetensors`` (the policy's state dict,
``policy.*``, and its Adam state, ``optimizer.*``) and ``X.json`` (:data:`FORMAT`: the SB3
policy class, ``net_arch``, activation, the observation and action spaces with their
bounds, the log-std and squash settings, the optimizer's settings, the steps trained, the
observation normalisation, the action curve and the weights' SHA-256). A run trained under
``VecNormalize`` keeps its statistics there too (``obs_rms.*`` and ``ret_rms.*`` tensors, the
settings in the JSON's ``obs_normalization``): :class:`SavedPolicy` normalises each
observation as training did, and a resume restores them. :func:`load_policy` rebuilds the SB3
policy from the JSON and loads the tensors with ``safetensors.torch.load_file``: no
``torch.load``, nothing unpickled, and the classes named in the JSON are looked up in fixed
tables, never imported by name.

An SB3 zip from elsewhere (no ``X.json`` beside it) holds cloudpickled objects, which run
code when loaded: :func:`policy_for` refuses it unless the caller passes ``allow_pickle``
(``--allow-pickle`` on the command line).

The rooms:

- :mod:`~rl.policies.format.files`: the two files, their hash, the gym spaces;
- :mod:`~rl.policies.format.ppo` and :mod:`~rl.policies.format.off_policy`: one codec per
  policy class (encode, decode, and what ``--init-from`` restores);
- :mod:`~rl.policies.format.normalization`: the VecNormalize statistics;
- :mod:`~rl.policies.format.load`: saving, loading and the pickle gate.

torch, safetensors and SB3 are imported when a policy is saved or loaded, so that
``import rl`` loads none of them.
"""

from rl.policies.format.files import (
           FORMAT,
           check_spaces,
           policy_algorithm,
           policy_files,
           read_policy,
           write_policy,
)
from rl.policies.format.load import SavedPolicy, load_policy, policy_for, save_policy
from rl.policies.format.normalization import ObsNormalizer, restore_normalization
from rl.policies.format.ppo import policy_state, ppo_kwargs, restore_optimizer

__all__ = ["FORMAT", "ObsNormalizer", "SavedPolicy", "check_spaces", "load_policy", "policy_algorithm",
           "policy_files", "policy_for", "policy_state", "ppo_kwargs", "read_policy", "restore_normalization",
           "restore_optimizer", "save_policy", "write_policy"]
