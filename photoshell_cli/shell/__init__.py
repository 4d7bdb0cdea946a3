"""The shell: the paper's energy on a triangle mesh, seen by the solvers through their protocol."""
