"""The ROS-free core of non-cooperative herding (Mohanty, Grover, Liu, Sycara).

Plain numpy and proxsuite: nothing here imports rclpy or a message package, so the core installs
with pip and its tests need no DDS. The nodes (herding_control, herding_sim) and the in-process
engine drive the same objects.

- the model: ``dynamics`` (eq. 1), ``barrier`` (the second-order barrier rows, eq. 7-11), ``qp``;
- the controllers: ``controllers`` (eq. 12, approach 1), ``dual`` (approach 2, Algorithm 1, with
  ``dual_agent`` and ``relay``), ``registry`` (name -> class), ``herding`` (what every dog runs);
- their parts: ``assignment``, ``graph``, ``robust`` and ``predict`` (the guards), ``estimation``,
  ``unicycle`` (the near-identity map), ``pose``;
- scenarios: ``scenario`` (the file format), ``catalog`` (the library in ``scenarios/``);
- the in-process world: ``integrate``, ``world``, ``engine``, ``summary`` (the run summary).
"""
