"""The faces: the `dlgjk` command line, the benchmarks and the figures. Nothing in the
package imports them."""
