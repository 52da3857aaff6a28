"""Design optimisation of the coaxial magnetic gear (thesis §5.2): objectives, weighted-sum runs,
pattern search, NSGA-II, FEM verification."""
