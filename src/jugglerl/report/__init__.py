"""``jugglerl report``: every experiment of the project, run or reused from a cache, in one HTML page
and a Markdown twin. experiment: what an experiment is; builtin: the project's experiments, listed;
registry: those and the plug-in packages' in report order; runner: config-hash cache and progress;
render: HTML/Markdown; paper: the paper's numbers. Imports go one way: experiment <- runner <- builtin
<- registry, runner <- render."""
