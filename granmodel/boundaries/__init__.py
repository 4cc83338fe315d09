"""Vibrating boundaries (Chapter 3): the plugin interface (``base``), the built-in flat wall and square
and skew bump arrays (``builtin``), and the transfer rates M, F, D written once over a collision rule
(``transfer``)."""
