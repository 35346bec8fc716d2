"""Research tooling of the herding stack, apart from the product.

``sweep`` (herd sweep: seeded Monte Carlo starts), ``winnable`` and ``witness`` (herd winnable: the
bound on what any policy can hold, and a dog trajectory that holds a start), ``results`` (the
renderer of docs/RESULTS.md, scripts/results) and ``bench`` (scripts/bench). The nodes and the
launcher never import it; ``herd`` finds its commands through the ``herding.commands`` entry points.
"""
