Header header
Cluster[] clusters
