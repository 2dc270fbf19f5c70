"""Grid maps from range beams."""

from robopercept.mapping.reflection import integrate_beams

__all__ = ["integrate_beams"]
