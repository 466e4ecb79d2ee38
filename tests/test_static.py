"""Static tyre loads against hand statics."""

import numpy as np

import bgjax

G = bgjax.STANDARD_GRAVITY


def test_static_tyre_loads_follow_statics():
    qc = bgjax.QuarterCar(300.0, 40.0, 2e4, 1500.0, 1.8e5, 50.0)
    np.testing.assert_allclose(bgjax.static_tyre_loads(qc), [340.0 * G], rtol=1e-12)
    fc = bgjax.FullCar(
        m_s=1200.0,
        I_xx=420.0,
        I_yy=1800.0,
        m_u=[40.0, 40.0, 35.0, 35.0],
        k_s=3e4,
        b_s=2200.0,
        k_t=2e5,
        b_t=60.0,
        a=1.1,
        b=1.5,
        t_f=1.5,
        t_r=1.48,
    )
    front = 1200.0 * 1.5 / 2.6 / 2 + 40.0
    rear = 1200.0 * 1.1 / 2.6 / 2 + 35.0
    want = G * np.array([front, front, rear, rear])
    np.testing.assert_allclose(bgjax.static_tyre_loads(fc), want, rtol=1e-10)
    hc = bgjax.HalfCar(
        m=600.0,
        J=250.0,
        m_1=42.0,
        m_2=38.0,
        k_1=3e4,
        k_2=3e4,
        b_1=2e3,
        b_2=2e3,
        k_p1=2e5,
        k_p2=2e5,
        b_p1=0.0,
        b_p2=0.0,
        alpha=1.2,
        l=0.4,
        l_m=0.3,
        l_s=0.5,
        l_i=0.2,
    )
    np.testing.assert_allclose(
        bgjax.static_tyre_loads(hc), G * np.array([342.0, 338.0]), rtol=1e-10
    )
