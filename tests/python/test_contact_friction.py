"""The explicit Coulomb friction of mpic.sim.contact against the physics of a sliding block:
on frictionless solver contacts, a block pushed harder than mu m g accelerates at
(F - mu m g) / m, one pushed more gently creeps at about v_s F / (mu m g), and the friction
force opposes the velocity with magnitude mu f_n."""
import mujoco
import numpy as np
import pytest

from mpic.sim.contact import CoulombFriction

XML = """
<mujoco>
  <option timestep="0.001" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="table" type="plane" size="5 5 0.1" contype="0" conaffinity="1" condim="1" friction="{mu} 0 0"/>
    <body name="block" pos="0 0 0.005">
      <freejoint/>
      <geom name="box" type="box" size="0.05 0.05 0.005" mass="{mass}" contype="1" conaffinity="0" condim="1" friction="0 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""


def slide(push, mu=0.3, mass=2.0, seconds=1.0, every=1):
    m = mujoco.MjModel.from_xml_string(XML.format(mu=mu, mass=mass))
    d = mujoco.MjData(m)
    cf = CoulombFriction(m, slip_speed=1e-3)
    b = m.body("block").id
    forces = []
    mujoco.mj_forward(m, d)
    d.xfrc_applied[b, 0] = push            # apply() adds and replaces its own part only
    for k in range(int(seconds / m.opt.timestep)):
        if k % every == 0:
            cf.apply(m, d)
            forces.append((np.array(cf.last_force), d.qvel[:3].copy()))
        mujoco.mj_step(m, d)
    return m, d, forces


@pytest.mark.parametrize("every", [1, 2])
def test_a_block_pushed_past_mu_m_g_accelerates_at_the_coulomb_rate(every):
    mu, mass, g = 0.3, 2.0, 9.81
    push = 2.0 * mu * mass * g
    m, d, forces = slide(push, mu, mass, seconds=1.0, every=every)
    v = d.qvel[0]
    expected = (push - mu * mass * g) / mass * 1.0           # from rest, 1 s
    assert v == pytest.approx(expected, rel=0.02)
    f, vel = forces[-1]
    assert f[0] == pytest.approx(-mu * mass * g, rel=0.02)   # |F| = mu f_n, against v
    assert abs(f[1]) < 1e-9 and abs(f[2]) < 1e-9


def test_a_gently_pushed_block_sticks_up_to_the_smoothing():
    # stick regime: the explicit viscous stick mu f_n / v_s is stable for mu g dt / v_s < 2
    # (a block: f_n = m g); 0.05 * 9.81 * 1 ms / 1 mm/s = 0.49
    mu, mass, g = 0.05, 2.0, 9.81
    push = 0.5 * mu * mass * g
    m, d, _ = slide(push, mu, mass, seconds=1.0)
    # the viscous stick below v_s: v = v_s F / sqrt((mu f_n)^2 - F^2)
    creep = 1e-3 * push / np.sqrt((mu * mass * g) ** 2 - push ** 2)
    # (the four corner contacts make the explicit stick oscillate slightly about it)
    assert abs(d.qvel[0]) == pytest.approx(creep, rel=0.25)
    assert abs(d.qpos[0]) < 1e-3                           # it stays put: 1 s at < 1 mm/s


def test_no_friction_without_mu_or_without_contact():
    m, d, forces = slide(5.0, mu=0.0, seconds=0.2)
    assert all(np.allclose(f, 0.0) for f, _ in forces)
    assert d.qvel[0] == pytest.approx(5.0 / 2.0 * 0.2, rel=0.02)   # frictionless: F / m
