"""The uncertain parameters of a boom: its joints' identified terms, with their covariance.

Each joint link loaded from a joint file contributes the parameters named in the file's
covariance (``"surface": {"covariance": ...}``, :class:`joints.io.jointfile.ParameterCovariance`),
or, for a file without one, its terms' ``std`` as a diagonal covariance.  The test mass of a
joint identified with its mass is part of the file's covariance but not of the boom, so its
row is dropped (the marginal of the others is the sub-matrix).  Links with a lookup table
and inline links carry no uncertainty here.

Names are ``link[J].<type>.<param>`` (``J`` 1-based as in the CLI; a second term of one
type in a link is ``<type>#2``), the spelling the sweep file uses for joint parameters.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> law = Surface((Linear(k=9000.0, c=2.0, std={"k": 30.0}),))
>>> p = boom_parameters(Boom((1.0,), (Link(law),)))
>>> p.names, float(p.std[0])
(('link[1].linear.k',), 30.0)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.io.jointfile import ParameterCovariance, load_joint
from joints.laws.base import term_labels
from joints.laws.surface import Surface
from structure.boom import Boom, Link

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class BoomParameters:
    """Uncertain joint parameters of a boom: names, values and covariance.

    Parameters
    ----------
    names : tuple of str   ``link[J].<type>.<param>``
    values : ndarray (p,)  [SI units]   the identified values (the boom's own)
    cov : ndarray (p, p)   their covariance (correlated within a joint, independent across
        joints, which were identified from separate records)
    where : tuple of (int, int, str)   per name: link index (0-based), term index, parameter
    """

    names: tuple[str, ...]
    values: Array
    cov: Array
    where: tuple[tuple[int, int, str], ...]

    @property
    def std(self) -> Array:
        """Standard errors [SI units]."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    @property
    def size(self) -> int:
        """Number of parameters p."""
        return len(self.names)


def _link_covariance(link: Link, given: ParameterCovariance | None = None
                     ) -> tuple[list[tuple[int, str]], Array]:
    """(term index, parameter) pairs and their covariance for one link."""
    law = link.law
    if not isinstance(law, Surface) or link.kind != "joint":
        return [], np.zeros((0, 0))
    cov_file = given
    if cov_file is None and link.source != "inline" and Path(link.source).is_file():
        joint = load_joint(link.source)
        if joint.surface is not None and joint.surface.types() == law.types():
            cov_file = joint.covariance
    if cov_file is not None:
        keep = [i for i, n in enumerate(cov_file.names) if n != "test_mass"]
        pairs = []
        for i in keep:
            idx, typ, par = cov_file.names[i].split(".")
            pairs.append((int(idx), par))
        return pairs, cov_file.matrix[np.ix_(keep, keep)]
    pairs = [(i, p) for i, t in enumerate(law.terms) for p in t.PARAMS if t.std.get(p, 0.0) > 0]
    var = [law.terms[i].std[p] ** 2 for i, p in pairs]
    return pairs, np.diag(var) if var else np.zeros((0, 0))


def boom_parameters(boom: Boom, covariances: Mapping[int, ParameterCovariance] | None = None
                    ) -> BoomParameters:
    """The uncertain joint parameters of a boom (module notes).

    Parameters
    ----------
    boom : Boom   joint links from files carry their file's covariance
    covariances : mapping of int -> ParameterCovariance, optional   per link (1-based) a
        covariance named as in the joint file, instead of the file's (for booms built in
        memory from identified joints)

    Returns
    -------
    BoomParameters   possibly empty (a boom of linear elements and tables)
    """
    names: list[str] = []
    values: list[float] = []
    where: list[tuple[int, int, str]] = []
    blocks: list[Array] = []
    given = dict(covariances or {})
    bad = [j for j in given if not 1 <= j <= boom.n_nodes]
    if bad:
        raise InputError(f"covariances: link {bad[0]} is not within 1..{boom.n_nodes}")
    for j, link in enumerate(boom.links):
        pairs, cov = _link_covariance(link, given.get(j + 1))
        if not pairs:
            continue
        assert isinstance(link.law, Surface)
        labels = term_labels(link.law.terms)
        for ti, par in pairs:
            names.append(f"link[{j + 1}].{labels[ti]}.{par}")
            values.append(float(getattr(link.law.terms[ti], par)))
            where.append((j, ti, par))
        blocks.append(cov)
    p = len(names)
    full = np.zeros((p, p))
    k = 0
    for b in blocks:
        n = b.shape[0]
        full[k:k + n, k:k + n] = b
        k += n
    return BoomParameters(tuple(names), np.array(values, float), full, tuple(where))


def with_parameters(boom: Boom, params: BoomParameters, theta: ArrayLike) -> Boom:
    """The boom with its joint parameters set to ``theta`` (and every term's ``std`` dropped).

    A parameter that must be >= 0 (a friction level, a microslip width, a gap) is clipped at
    0: a draw from the Gaussian approximation may cross it where the physics cannot.

    Parameters
    ----------
    boom : Boom
    params : BoomParameters   from :func:`boom_parameters` of the same boom
    theta : array (p,)  [SI units]
    """
    th = np.asarray(theta, float)
    if th.shape != (params.size,):
        raise InputError(f"theta must hold {params.size} values, got shape {th.shape}")
    if not np.all(np.isfinite(th)):
        raise InputError("theta has non-finite values")
    changes: dict[int, dict[int, dict[str, float]]] = {}
    for (j, ti, par), val in zip(params.where, th, strict=True):
        changes.setdefault(j, {}).setdefault(ti, {})[par] = float(val)
    links = list(boom.links)
    for j, link in enumerate(links):
        law = link.law
        if not isinstance(law, Surface):
            continue
        per_term = changes.get(j, {})
        terms = []
        for ti, t in enumerate(law.terms):
            upd = {p: (max(v, 0.0) if p in t.NONNEGATIVE else v)
                   for p, v in per_term.get(ti, {}).items()}
            # the terms' own std would be propagated by every linearization: not wanted here
            terms.append(dataclasses.replace(t, **upd, std={}))
        links[j] = dataclasses.replace(link, law=dataclasses.replace(law, terms=tuple(terms)))
    return boom.replace(links=tuple(links))
