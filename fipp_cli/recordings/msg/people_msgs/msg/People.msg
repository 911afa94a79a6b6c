Header header
Person[] people
