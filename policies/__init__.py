"""The science of homolift: dynamics models, homogeneity transformations, RLS,
the DDPG trainer and baselines, the genetic-programming homogenizer, the numpy
policy runtime and the trained artifacts in ``policies/zoo``."""

__all__: list[str] = []
