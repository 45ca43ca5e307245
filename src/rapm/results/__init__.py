"""Results: the files a run or a study leaves — result sets written whole or not at all
(:mod:`.resultset`), output paths checked before any work (:mod:`.outpaths`), atomic writers
with provenance (:mod:`.output`), the per-run Parquet table (:mod:`.tables`), results read back
(:mod:`.load`), Markdown report builders (:mod:`.report`) and the claim/write steps every
writing command shares (:mod:`.writing`)."""
