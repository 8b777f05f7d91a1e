"""The tests' independent references: the four-bar's closed form from its energies (mpmath, 40 digits).

It lives in the gallery (``linexport.models.fourbar_closed_form``) so that ``linexport bench`` measures
errors against it too; it shares no code with the linearizers it checks (see its docstring).
"""

from linexport.models.fourbar_closed_form import fourbar

__all__ = ["fourbar"]
