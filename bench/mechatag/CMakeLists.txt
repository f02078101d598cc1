# The independent development sample's loader, noise model and scoring
# (shared/data/mechatag-dev beside the checkout), for the bench and the tests.
add_library(raf_mechatag_devsample STATIC dev_sample.cpp)
target_include_directories(raf_mechatag_devsample PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(raf_mechatag_devsample PUBLIC raf_mechatag opencv_imgcodecs PRIVATE raf_warnings)
target_compile_definitions(raf_mechatag_devsample PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")

# bench_mechatag: the paper's Table 3 on simulator plates, ours vs OpenCV,
# and the development sample.
add_executable(bench_mechatag bench_mechatag.cpp)
target_link_libraries(bench_mechatag PRIVATE raf_mechatag raf_mechatag_devsample raf_sim_plate
                                             opencv_features2d CLI11::CLI11 raf_warnings)
target_compile_definitions(bench_mechatag PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}"
                           RAF_REPORT_SOURCE="${RAF_SOURCE_DIR}/services/report/raf-report")
add_test(NAME bench_mechatag_quick COMMAND bench_mechatag --quick)
set_tests_properties(bench_mechatag_quick PROPERTIES LABELS bench TIMEOUT 300)


# The bench writes its MechaTag report of the development sample: the report's
# per-case figures must be the bench's own replies (32 images, none wrong).
add_test(NAME bench_mechatag_figures
         COMMAND sh -c "rm -rf \"$1\" && \"$0\" --dev-only --figures \"$1\" >/dev/null && /usr/bin/python3 -c \"import json,sys; d=json.load(open(sys.argv[1]+'/figures.json')); n=d['numbers']; c=n['per_case']; assert n['images']==32, n['images']; assert len(c)==8, c.keys(); assert all(v['wrong']==0 for v in c.values()); print('report figures: 32 images, 8 cases, no wrong answer')\" \"$1\""
                 $<TARGET_FILE:bench_mechatag> ${CMAKE_CURRENT_BINARY_DIR}/dev-figures)
set_tests_properties(bench_mechatag_figures PROPERTIES LABELS "bench;report" TIMEOUT 300)

# --noise-draws N scores N independent noisy images of each development image
# together: the report's replies are N times the sample's, draw 0 the default's.
add_test(NAME bench_mechatag_noise_draws
         COMMAND sh -c "rm -rf \"$1\" && \"$0\" --dev-only --noise-draws 2 --figures \"$1\" >/dev/null && /usr/bin/python3 -c \"import json,sys; lines=[json.loads(l) for l in open(sys.argv[1]+'/dev-detect.jsonl')]; assert len(lines)==64, len(lines); names=sorted(l['image'] for l in lines); assert all(names.count(n)==2 for n in names), 'each image twice'; print('64 noisy replies, each image twice')\" \"$1\""
                 $<TARGET_FILE:bench_mechatag> ${CMAKE_CURRENT_BINARY_DIR}/dev-draws)
set_tests_properties(bench_mechatag_noise_draws PROPERTIES LABELS bench TIMEOUT 300)
