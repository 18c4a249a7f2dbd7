"""Case studies of the dissertation, figure scripts and the command line (the top floor).

Each case module assembles its data from the dissertation (and states which reading of
ambiguous data it uses), calls ``controllers`` and ``robustsets``, and hands plain arrays
to figure functions registered in :mod:`cases.figures` by dissertation number.
"""
