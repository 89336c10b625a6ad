"""The report of a run (ROS-free): its metrics as the paper reports them (``metrics``), plots
like the paper's figures and arm.gif (``plots``), and the look the GIF shares with the
browser viewer (``look``)."""
