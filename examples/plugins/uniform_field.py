"""A uniform body force (e.g. gravity): f_i = m_i g on every particle -- a worked example of a plug-in term.

Load it with ``spherofuse run examples/plugins/uniform_field.toml --plugin examples/plugins/uniform_field.py``
(or ``spherofuse.load_plugin(path)`` in Python).  Its table::

    [interactions.uniform_field]
    acceleration = [0.0, 0.0, -0.01]     # g, in length / time^2

With damping off and nothing else acting on the centre of mass, it moves by g t^2 / 2 (checked by
tests/engine/test_plugins.py).  The force loop is a Numba kernel over flat float64 arrays, as every term's is.
"""

from numba import njit, prange

from spherofuse.forces.base import Term
from spherofuse.schema import Key


@njit(parallel=True, cache=True)
def add_uniform_field(m, g0, g1, g2, force):
    """force_i += m_i g (in place)."""
    for i in prange(m.shape[0]):
        force[i, 0] += m[i] * g0
        force[i, 1] += m[i] * g1
        force[i, 2] += m[i] * g2


class UniformField(Term):
    """A uniform acceleration field g acting on every particle: f_i = m_i g (e.g. gravity)."""

    name = "uniform_field"
    table = "interactions.uniform_field"
    keys = {
        "acceleration": Key("vec3", [0.0, 0.0, 0.0], "length/time^2",
                            "Acceleration g of the field; every particle feels m_i g. [0, 0, 0] = off."),
    }

    @classmethod
    def setup(cls, scenario, state):
        table = cls.options(scenario)  # None when the scenario has no [interactions.uniform_field]
        if table is None or not any(table["acceleration"]):
            return None
        return cls(table["acceleration"])

    def __init__(self, g):
        self.g = [float(c) for c in g]

    def add_forces(self, state, force):
        add_uniform_field(state.m, self.g[0], self.g[1], self.g[2], force)

    def describe(self):
        return f"uniform_field: acceleration {self.g}"
