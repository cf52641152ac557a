"""Data whose interpolant crosses the negative real axis, or dips towards -1, between two samples."""

import control as ct
import numpy as np
from scipy import optimize

from stagelab.control import loop_margins
from stagelab.control.loopdata import FrdInterpolant

F = np.geomspace(1.0, 100.0, 5)
# |L| = 0.9; the phase spline through -179 deg at two neighbouring samples passes -180 deg twice between them
L = 0.9 * np.exp(1j * np.radians([-100.0, -179.0, -179.0, -100.0, -50.0]))


def test_two_phase_crossovers_of_the_interpolant_inside_one_data_interval_are_both_found():
    fi = np.geomspace(F[0], F[-1], 200_001)
    a = np.angle(-FrdInterpolant(F, L)(fi))
    want = fi[1:][(np.sign(a[:-1]) * np.sign(a[1:]) < 0) & (np.abs(np.diff(a)) < 1)]
    m = loop_margins((F, L))
    assert want.size == 2 and F[1] < want[0] < want[1] < F[2]
    np.testing.assert_allclose(m.phase_crossovers_hz, want, rtol=1e-4)
    np.testing.assert_allclose(m.gain_margins_db, -20 * np.log10(0.9), atol=1e-9)
    np.testing.assert_allclose(m.modulus_margins, 0.1, atol=1e-9)


# a coarse record whose rows at 0.509 and 0.599 Hz were rounded onto |L| = 1: the re-im cubic spline through
# it dips to |1 + L| = 0.85 near 0.86 Hz, below every sample (the lowest, 1.0011, is the last one)
F_COARSE = np.array([0.00033333333333333332, 0.00057205039848404822, 0.00098172497521727521, 0.0016847884898243562, 0.0028913517808960834, 0.0049619968152575028, 0.0085155367663338997, 0.014613948601460624, 0.025079745362672854, 0.04304063498578644, 0.073864237183876816, 0.12676219894427099, 0.21754309925635332, 0.37333684985115539, 0.50948982311615088, 0.59910394271599143, 0.64070248117839901, 1.0995423290034652, 1.8869808823695324, 3.2383444970738169, 5.5574887799391126, 9.5374910134043827, 16.367776604268048])
L_COARSE = np.array([
    10.831584901750221+0.020050097617051128j,
    10.831428552797691+0.034408234972538053j,
    10.830968110521018+0.059045872232469501j,
    10.829612311376486+0.10131213196667516j,
    10.825621706601465+0.17376838005308484j,
    10.813889979240278+0.29771564961837221j,
    10.779521646637008+0.50842666447206375j,
    10.679865951847148+0.86012034931073211j,
    10.399259773927907+1.4163224037612117j,
    9.6697671819793474+2.1669158861259623j,
    8.1026715817684547+2.7786166826468479j,
    5.7257212726165978+2.5547818841453092j,
    3.3414751800372882+1.4943636631650938j,
    1.610471285205233+0.55549362695794668j,
    0.96551080435010683+0.26036299023326959j,
    0.97312955615064256+0.23025826140673752j,
    0.65405985367156705+0.14768633264975739j,
    0.23910280744289739+0.032835812795797545j,
    0.083412521736472803+0.0067754527186104051j,
    0.028590615443361445+0.0013602043787568096j,
    0.009739103249061307+0.0002704603319436698j,
    0.0033104498451692397+5.3601167611927142e-05j,
    0.0011244464654902146+1.0611045345305035e-05j])


def test_modulus_margin_of_data_is_the_interpolants_dip_below_every_sample():
    frd = ct.frd(L_COARSE, 2 * np.pi * F_COARSE, smooth=True)
    fi = np.geomspace(F_COARSE[0], F_COARSE[-1], 400_001)
    dense = np.abs(1 + np.asarray(frd(2j * np.pi * fi))).min()
    m = loop_margins((F_COARSE, L_COARSE), interpolation="re-im")
    assert dense < np.abs(1 + L_COARSE).min() - 0.1
    assert m.modulus_margin <= dense * (1 + 1e-9)
    np.testing.assert_allclose(m.modulus_margin, dense, rtol=1e-6)
    assert m.modulus_margin in m.modulus_margins and "modulus_margin" not in m.edge_hits


# 17 rows from 3e-4 to 263 Hz: the re-im spline between the last two (113 and 263 Hz) rises to |1 + L| = 22 and
# dips to 0.0653 just below the last row, whose own |1 + L| (1.001) is lower than its neighbour's
F_END = np.geomspace(1 / 3000, 263.3861842483833, 17)
L_END = np.array([
    1.3668664946264257-12.253290809528954j, 1.360249997170463-12.254781761635119j,
    1.3447828271131388-12.258237475512793j, 1.3086069593850402-12.26615822901713j,
    1.2239013292303553-12.28382241878637j, 1.025148265656369-12.320466650065168j,
    0.5578266537103568-12.380632437477123j, -0.5299019766272248-12.383090325263339j,
    -2.825470651863324-11.724882114541936j, -5.721473807093534-8.59881618005989j,
    -5.804122364005436-4.014751039459477j, -4.794077779139913-2.266822028090127j,
    4.128650990166098-1.5736283448116664j, 0.2577601999121759-0.005357914004846694j,
    0.036242887113900425-0.00010588286668260574j, 0.006034818463670656-2.935654455246268e-06j,
    0.0010638154672880746-9.122397988942864e-08j])


def test_a_dip_of_the_interpolant_inside_the_last_data_interval_is_the_modulus_margin():
    frd = ct.frd(L_END, 2 * np.pi * F_END, smooth=True)
    dense = optimize.minimize_scalar(lambda f: abs(1 + complex(frd(2j * np.pi * f))), bounds=(262.0, 262.5),
                                     method="bounded", options={"xatol": 1e-10}).fun
    m = loop_margins((F_END, L_END), interpolation="re-im")
    assert dense < 0.066 and m.modulus_margin <= dense * (1 + 1e-9)
    np.testing.assert_allclose(m.modulus_margin, dense, rtol=1e-8)
    assert 262.0 < m.peak_sensitivity_hz < 262.5 and m.modulus_margin in m.modulus_margins
