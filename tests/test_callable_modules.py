"""Modules named like their main function are callable and stay modules."""

import importlib

import numpy as np

import bingham_bayes as bb
from bingham_bayes import pmlsm


def test_modules_stay_modules_and_call_their_function():
    ident = importlib.import_module("bingham_bayes.pmlsm.identify")
    valid = importlib.import_module("bingham_bayes.pmlsm.validate")
    tlsmod = importlib.import_module("bingham_bayes.tls")
    assert pmlsm.identify is ident and pmlsm.validate is valid and bb.tls is tlsmod
    assert hasattr(ident, "PMLSMRGTLS") and hasattr(valid, "ato_speed")

    params = pmlsm.PMLSMParams.table_7_1()
    T_s = pmlsm.TABLE_7_1_T_S
    u = pmlsm.prgs(600, T_s=T_s, T_u=2e-3, rng=0)
    rec = pmlsm.simulate(params, u, T_s=T_s, noise_cov=0.01 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    a = pmlsm.identify(rec, backend="numpy", record_every=100)
    b = ident.identify(rec, backend="numpy", record_every=100)
    np.testing.assert_array_equal(a.posterior.mean, b.posterior.mean)
    theta = a.posterior.mean
    np.testing.assert_array_equal(pmlsm.validate(theta, rec).mse, valid.validate(theta, rec).mse)
