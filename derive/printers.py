"""Expression printers for the NumPy and C99 backends.

Both expand small integer powers into products (x*x, never pow(x, 2) or x**2), print the
wrap onto (−π, π] as a call to a floor-mod helper (never fmod), and refuse any function
or power they do not know rather than print something that may not compile.
The C printer writes every literal through ANGLESTATE_R() and every math function through
an anglestate_* macro, so that one source compiles for double and for float.
"""

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.precedence import PRECEDENCE

from .functions import Fabs, InfinityUnlessPositive, Sinc, SincDerivative, SinCos, WrapAngle

MAX_EXPANDED_POWER = 4

# sympy function name -> (C macro, NumPy callable)
FUNCTIONS = {
    "sin": ("anglestate_sin", "np.sin"),
    "cos": ("anglestate_cos", "np.cos"),
    "tan": ("anglestate_tan", "np.tan"),
    "atan2": ("anglestate_atan2", "np.arctan2"),
    "Abs": ("anglestate_fabs", "np.abs"),
    "ceiling": ("anglestate_ceil", "np.ceil"),
    "Max": ("anglestate_fmax", "np.maximum"),
    "Min": ("anglestate_fmin", "np.minimum"),
    Fabs.__name__: ("anglestate_fabs", "np.abs"),
    WrapAngle.__name__: ("anglestate_wrap_angle", "_wrap_angle"),
    Sinc.__name__: ("anglestate_sinc", "_sinc"),
    SincDerivative.__name__: ("anglestate_sinc_derivative", "_sinc_derivative"),
    InfinityUnlessPositive.__name__: ("anglestate_infinity_unless_positive", "_infinity_unless_positive"),
    SinCos.__name__: (None, "_sin_cos"),  # NumPy only (codegen.sin_cos_pairs); C's sin and cos share by CSE
}


_ORDERED_TERMS = {}


def _ordered_terms(printer, expr, order):
    """printer._as_ordered_terms(expr, order), computed once for both backends: sorting
    the terms of a sum by their sort keys is most of the cost of printing it."""
    order = order or printer.order
    if order in ("old", "none"):
        return printer._as_ordered_terms(expr, order=order)
    key = (expr, order)
    try:
        return list(_ORDERED_TERMS[key])
    except KeyError:
        terms = _ORDERED_TERMS[key] = tuple(expr.as_ordered_terms(order=order))
        return list(terms)


class _ExpandedPowers:
    """Shared power and function printing: products for |n| <= 4, sqrt for halves."""

    one = "1"
    sqrt_name = ""
    backend = 0  # index into FUNCTIONS values

    def doprint(self, expr, assign_to=None):
        """The code of expr, memoized per printer: render_module prints each module's specs
        with one printer, and the specs of a module share their stages (the triangulation's
        position and J), so ~40 % of the statements recur. doprint starts from empty state,
        so its text is a function of the expression alone."""
        if assign_to is not None:
            return super().doprint(expr, assign_to)
        memo = self.__dict__.setdefault("_printed", {})
        try:
            return memo[expr]
        except KeyError:
            text = memo[expr] = super().doprint(expr)
            return text

    def _print_Pow(self, expr):
        base, exp = expr.args
        if exp == sp.Rational(1, 2):
            return f"{self.sqrt_name}({self._print(base)})"
        if exp == -sp.Rational(1, 2):
            return f"({self.one}/{self.sqrt_name}({self._print(base)}))"
        if exp.is_Integer and 1 <= abs(int(exp)) <= MAX_EXPANDED_POWER:
            factor = self.parenthesize(base, PRECEDENCE["Mul"], strict=False)
            product = "*".join([factor] * abs(int(exp)))
            return f"({product})" if exp > 0 else f"({self.one}/({product}))"
        raise NotImplementedError(f"no printer for the power {expr}")

    def _print_Add(self, expr, order=None):
        """A sum with its positive terms first (stable): a − b, never −b + a, so that
        NumPy does not negate an array before adding it."""
        terms = _ordered_terms(self, expr, order)
        printed = [(term, self._print(term)) for term in terms]
        printed = [tp for tp in printed if not tp[1].startswith("-")] + [tp for tp in printed if tp[1].startswith("-")]
        precedence_add = PRECEDENCE["Add"]
        parts = []
        for term, text in printed:
            sign = "+"
            if text.startswith("-") and not term.is_Add:
                sign, text = "-", text[1:]
            if term.is_Add or self._precedence(term) < precedence_add:
                text = f"({text})"
            parts.extend([sign, text])
        sign = parts.pop(0)
        return ("" if sign == "+" else sign) + " ".join(parts)

    def _precedence(self, expr):
        from sympy.printing.precedence import precedence

        return precedence(expr)

    helpers = None  # a set: the names of the generated helpers printed (codegen.print_function)

    def _helper(self, name):
        """name, recorded in ``helpers`` when it is one of the generated helpers (_name)."""
        if name.startswith("_") and self.helpers is not None:
            self.helpers.add(name)
        return name

    def _print_call(self, expr):
        name = FUNCTIONS[type(expr).__name__][self.backend]
        if name is None:
            raise NotImplementedError(f"no printer for the function {type(expr).__name__} in this backend")
        name = self._helper(name)
        args = [self._print(a) for a in expr.args]
        if type(expr) in (sp.Max, sp.Min):  # n-ary in sympy, binary in C and NumPy
            text = args[0]
            for arg in args[1:]:
                text = f"{name}({text}, {arg})"
            return text
        return f"{name}({', '.join(args)})"

    def _print_Function(self, expr):
        if type(expr).__name__ in FUNCTIONS:
            return self._print_call(expr)
        raise NotImplementedError(f"no printer for the function {type(expr).__name__}")


for _name in FUNCTIONS:
    setattr(_ExpandedPowers, f"_print_{_name}", _ExpandedPowers._print_call)


def _binary_fraction(expr):
    """True for a rational p/q with q a power of two (exact as a double literal)."""
    q = int(expr.q)
    return q & (q - 1) == 0 and abs(int(expr.p)) < 2**53


class NumpyExpressionPrinter(_ExpandedPowers, NumPyPrinter):
    """Prints element-wise NumPy expressions over arrays of any shape.

    ``sin_cos_pairs``: every sin(a) and cos(a) comes from one call of a pair helper
    (codegen.sin_cos_pairs), one of two:

    * ``s, c = _sin_cos(a)`` (the default): the algorithm of the C's inline anglestate_sin
      and anglestate_cos (derive/trigonometry.py), the same IEEE operations in the same
      order, so NumPy and C compute bit-identical sines and cosines.
    * ``s, c = _sin_cos_tangent(a)`` (``tangent_sin_cos``, per module: the triangulation):
      from one np.tan of the half angle (in_place.SIN_COS_TANGENT), which NumPy vectorizes.
      Finite at a = π (no pseudo-singularity), within 5.6e-16 absolute of the C's but not
      bit-identical, so a row within rounding of a singular threshold may be refused by one
      backend and not the other.

    ``exact_atan2`` (per module) prints atan2 as the bit-identical ``_atan2`` (the
    angular-state prediction, whose atan2 values become the filter's state); elsewhere
    np.arctan2. Why each choice: docs/mathematics.md, "Where NumPy uses which".
    """

    one = "1.0"
    sqrt_name = "np.sqrt"
    backend = 1
    sin_cos_pairs = True

    def __init__(self, exact_atan2=False, tangent_sin_cos=False):
        super().__init__({"fully_qualified_modules": False, "allow_unknown_functions": False})
        self.exact_atan2 = exact_atan2
        self.tangent_sin_cos = tangent_sin_cos

    def _print_SinCos(self, expr):
        if not self.tangent_sin_cos:
            return self._print_call(expr)
        return f"{self._helper('_sin_cos_tangent')}({self._print(expr.args[0])})"

    def _print_atan2(self, expr):
        if not self.exact_atan2:
            return self._print_call(expr)
        return f"{self._helper('_atan2')}({', '.join(self._print(a) for a in expr.args)})"

    def _print_Float(self, expr):
        return repr(float(expr))

    def _print_Integer(self, expr):
        return f"{int(expr)}.0"

    def _print_Rational(self, expr):
        if _binary_fraction(expr):
            return repr(float(expr))
        return f"({expr.p}.0/{expr.q}.0)"

    def _print_Pi(self, expr):
        return "np.pi"


class CExpressionPrinter(_ExpandedPowers, C99CodePrinter):
    """Prints C99 expressions in anglestate_real through the macros of anglestate_common.h."""

    one = "ANGLESTATE_R(1.0)"
    sqrt_name = "anglestate_sqrt"
    backend = 0

    def _literal(self, value):
        text = repr(abs(value))
        if "." not in text and "e" not in text:
            text += ".0"
        literal = f"ANGLESTATE_R({text})"
        return f"-{literal}" if value < 0 else literal

    def _print_Float(self, expr):
        return self._literal(float(expr))

    def _print_Integer(self, expr):
        return self._literal(float(int(expr)))

    def _print_Rational(self, expr):
        if _binary_fraction(expr):
            return self._literal(float(expr))
        return f"({self._literal(float(expr.p))}/{self._literal(float(expr.q))})"

    def _print_Pi(self, expr):
        return "ANGLESTATE_PI"


# sympy function name -> scalar Python callable (plain floats; the _*_float helpers of
# generated/py/_helpers.py reproduce the C's algorithms where NumPy's do)
SCALAR_FUNCTIONS = {
    "sin": "math.sin",
    "cos": "math.cos",
    "tan": "math.tan",
    "atan2": "math.atan2",
    "Abs": "abs",
    "ceiling": "_ceil_float",
    "Max": "_max_float",
    "Min": "_min_float",
    Fabs.__name__: "abs",
    WrapAngle.__name__: "_wrap_angle_float",
    Sinc.__name__: "_sinc_float",
    SincDerivative.__name__: "_sinc_derivative_float",
    InfinityUnlessPositive.__name__: "_infinity_unless_positive_float",
    SinCos.__name__: "_sin_cos_float",
}


class ScalarExpressionPrinter(NumpyExpressionPrinter):
    """Prints plain-float Python expressions (the ``scalar`` backend): the NumPy printer's
    operations in the same order, on Python floats, with ``math`` and the float helpers
    instead of ufuncs. Sines and cosines always come from ``_sin_cos_float``, the C's
    algorithm (bit-identical to the C, and to NumPy where NumPy uses ``_sin_cos``; within
    a few ulps of the half-angle ``_sin_cos_tangent`` of the triangulation's NumPy module);
    atan2 is the bit-identical ``_atan2_float`` (the scalar backend is always given
    ``exact_atan2``: its kernels are the C's to the bit, so the filter programs printed in
    Python and in C take the same steps; math.atan2 is within an ulp). A division by zero, a math domain
    error or an overflow raises in Python: the generated kernel catches it and evaluates
    that call with the NumPy kernel instead (IEEE inf and NaN, as the batch kernels)."""

    sqrt_name = "math.sqrt"

    def __init__(self, exact_atan2=False):
        super().__init__(exact_atan2=exact_atan2, tangent_sin_cos=False)

    def _print_call(self, expr):
        name = self._helper(SCALAR_FUNCTIONS[type(expr).__name__])
        args = [self._print(a) for a in expr.args]
        return f"{name}({', '.join(args)})"  # Max and Min n-ary: one call, NaN propagating

    def _print_SinCos(self, expr):
        return self._print_call(expr)

    def _print_atan2(self, expr):
        if not self.exact_atan2:
            return self._print_call(expr)
        return f"{self._helper('_atan2_float')}({', '.join(self._print(a) for a in expr.args)})"

    def _print_Pi(self, expr):
        return "math.pi"


for _name in SCALAR_FUNCTIONS:
    if _name not in ("SinCos", "atan2"):
        setattr(ScalarExpressionPrinter, f"_print_{_name}", ScalarExpressionPrinter._print_call)
