"""Time: the runner (one loop for compiled and Python controllers, the result), the parts it
drives block by block (blocks.py: the compiled loop, a block's inputs, the rows, the thermal
node's schedule), the totals accumulated from every physics step and the metrics made from
them."""
