"""World models: the dynamics fitted from logged transitions along a causal graph, and planned with.

* [`crl_sb3.world_model.tables`][]: the one conditional-table estimator (Dirichlet smoothing,
  backoff and its [`Backoff`][crl_sb3.world_model.tables.Backoff] records and warning);
* [`FactoredWorldModel`][crl_sb3.world_model.factored_model.FactoredWorldModel]: any env a
  ``FactorSpec`` describes (transitions, reward and termination fitted, planned by ``crl_sb3.mdp``);
* [`CausalWorldModel`][crl_sb3.world_model.session_head.CausalWorldModel]: the RT env's head
  (the known reward of eq. 1-4, the GiveChoice outcomes, ``to_patient_model``, ``planned_prior``),
  with its review for a clinician and its JSON file;
* [`DynaModel`][crl_sb3.world_model.dyna_counts.DynaModel]: Dyna's online counts and planning update;
* [`learned_world_model`][crl_sb3.world_model.learn.learned_world_model]: data, PC's graph and the
  fitted model in one call.

Needs the ``causal`` extra (pandas; scipy for the review's intervals), as ``crl_sb3.causal`` does;
``import crl_sb3`` alone does not import it.
"""

from crl_sb3.world_model.dyna_counts import DynaModel, WorldModelSpec
from crl_sb3.world_model.factored_model import FactoredWorldModel, factored_parents
from crl_sb3.world_model.io import is_world_model_file
from crl_sb3.world_model.learn import learned_world_model
from crl_sb3.world_model.rt_graph import graph_parents
from crl_sb3.world_model.session_head import CausalWorldModel
from crl_sb3.world_model.tables import UNFACTORED, Backoff, WorldModelError

__all__ = [
    "UNFACTORED",
    "Backoff",
    "CausalWorldModel",
    "DynaModel",
    "FactoredWorldModel",
    "WorldModelError",
    "WorldModelSpec",
    "factored_parents",
    "graph_parents",
    "is_world_model_file",
    "learned_world_model",
]
