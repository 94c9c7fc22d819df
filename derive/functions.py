"""sympy functions with a fixed meaning in generated code (the printers know them)."""

import sympy as sp


class WrapAngle(sp.Function):
    """wrap(a) = a − 2π·ceil((a − π)/2π), the floor-mod wrap onto (−π, π].

    Applied to output values only. Differentiating through it is an error: Jacobians are
    taken of the unwrapped expression, whose derivative is the same wherever the wrap is
    continuous.
    """

    nargs = 1

    def fdiff(self, argindex=1):
        raise TypeError("WrapAngle must not be differentiated: differentiate the unwrapped angle")


class Fabs(sp.Function):
    """|a|, left unevaluated: sympy's Abs pulls signs and factors out of its argument, which
    hides the shared subexpression from CSE (the reliability's 1/|E|² would be computed twice)."""

    nargs = 1

    def fdiff(self, argindex=1):
        raise TypeError("Fabs is for output values only")


class InfinityUnlessPositive(sp.Function):
    """0 where both arguments are > 0, +∞ otherwise (NaN included). Added to the
    reliability 1/|D| with the two consistency terms, it makes a triangulation whose
    bearing differences match only modulo π singular."""

    nargs = 2

    def fdiff(self, argindex=1):
        raise TypeError("InfinityUnlessPositive is for output values only")


class Sinc(sp.Function):
    """sinc(x) = sin(x)/x, 1 at x = 0 (unnormalized). Printed as a helper that is exact at 0."""

    nargs = 1

    def fdiff(self, argindex=1):
        return SincDerivative(self.args[0])


class SincDerivative(sp.Function):
    """sinc'(x) = (x·cos x − sin x)/x², 0 at x = 0. The helper uses the series
    −x/3 + x³/30 − x⁵/840 + x⁷/45360 for |x| < 0.1, where the quotient cancels."""

    nargs = 1

    def fdiff(self, argindex=1):
        raise TypeError("second derivatives of sinc are not generated")


class SinCos(sp.Function):
    """The pair (sin x, cos x) of one evaluation (codegen.sin_cos_pairs; NumPy's _sin_cos)."""

    nargs = 1

    def fdiff(self, argindex=1):
        raise TypeError("SinCos appears only after differentiation, in printed code")
