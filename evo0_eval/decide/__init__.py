"""Decision statistics a lab needs before and beside a campaign: intervals, comparisons,
power and minimum detectable effects, each for the test the report actually runs.

Pure functions over counts and rates (numpy, scipy, statsmodels and the report's own
statistics); the only I/O is the on-disk cache of Boschloo rejection regions.
"""
