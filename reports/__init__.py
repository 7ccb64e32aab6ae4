"""Reports of studies: rows that set two arms side by side with a test and the claimed ordering (``rows``), time
to convergence as censored survival data (``survival``), and pages written from the studies' records
(``pages``, ``index``).  Nothing here knows the thesis: a set of pages is a ``pages.Book``."""
