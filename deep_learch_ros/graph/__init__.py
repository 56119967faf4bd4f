"""Tools that start and watch whole node graphs: the ``deep-learch-graph`` runner, scripting."""
